"""Errors of the animation path, in the project's family (:mod:`amateur_drawings.errors`)."""

from __future__ import annotations

from amateur_drawings.errors import AmateurDrawingsError


class AnimationError(AmateurDrawingsError):
    """A character, motion, retarget config or model cannot be used to animate."""


class BvhError(AnimationError):
    """A BVH file is malformed; the message names the file and the line."""


class CharacterError(AnimationError):
    """A character folder (texture.png, mask.png, char_cfg.yaml) is missing a file or inconsistent."""
