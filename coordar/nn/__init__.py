"""The CoordAR network: ROC tokenizer, encoders, fusion, masked-AR decoder, assembled model."""
