"""Dataset generation, training and evaluation of the detector and of ActivePerceptionNet."""
