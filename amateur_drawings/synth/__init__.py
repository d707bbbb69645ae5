"""Synthetic photographs of children's drawings of the human figure, with exact COCO ground truth.

The toolkit's embedded default dataset: :func:`generate_sample` makes one photo and its figures' masks,
boxes and 17 keypoints; :func:`write_dataset` writes a resumable COCO dataset, optionally with a
"user-accepted" noisy copy of the labels (:func:`apply_label_noise`). Every knob is in :class:`SynthConfig`.
"""

from amateur_drawings.synth.config import SynthConfig
from amateur_drawings.synth.generate import write_dataset
from amateur_drawings.synth.label_noise import NoisyLabel, apply_label_noise
from amateur_drawings.synth.sample import SynthFigure, SynthSample, generate_sample

__all__ = ["NoisyLabel", "SynthConfig", "SynthFigure", "SynthSample", "apply_label_noise", "generate_sample",
           "write_dataset"]
