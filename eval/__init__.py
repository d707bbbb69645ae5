"""Evaluation harnesses: COCO mAP, animation success, human review (uses :mod:`amateur_drawings`)."""
