"""Fine-tuning the detector and the pose model (uses :mod:`amateur_drawings`, never the reverse)."""
