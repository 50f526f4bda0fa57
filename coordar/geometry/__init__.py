"""Pure geometry: transforms, pinhole camera, ROC maps, zoom-in crops."""
