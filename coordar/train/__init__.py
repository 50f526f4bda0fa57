"""Training of the ROC tokenizer and the CoordAR estimator (``coordar train ...``)."""
