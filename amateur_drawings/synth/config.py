"""Every knob of the synthetic generator: what is drawn, on what paper, photographed how, and labelled how badly.

Probabilities are per image (or per figure, where the field says so) and rates are fractions in ``[0, 1]``.
Categorical choices are typed weight tables, so that a typo in a key fails at load time.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np
from pydantic import Field, model_validator

from amateur_drawings.config.base import StrictModel


def _probability(default: float):
    return Field(default=default, ge=0.0, le=1.0)


class Weights(StrictModel):
    """Base of the categorical weight tables; weights need not sum to one."""

    @model_validator(mode="after")
    def _some_weight(self):
        values = list(self.model_dump().values())
        if any(v < 0 for v in values) or sum(values) <= 0:
            raise ValueError(f"{type(self).__name__}: weights must be >= 0 with a positive sum, got {values}")
        return self

    def sample(self, rng: np.random.Generator) -> str:
        names = list(type(self).model_fields)
        weights = np.array([getattr(self, name) for name in names], dtype=np.float64)
        return names[int(rng.choice(len(names), p=weights / weights.sum()))]


class SchemaWeights(Weights):
    """Developmental figure schemas (paper, Background: tadpole -> transitional -> conventional).

    The uploads are mostly conventional figures: the three real characters shipped in
    ``amateur_drawings/sample_data/characters`` (AnimatedDrawings' example characters 1-3) all have a torso;
    tadpoles are where children *begin* (paper, Background and its schema figure, Cox 2014), while the dataset
    holds "amateur drawings" by people of any age. Tadpoles and transitional figures stay as a minority for
    variety (their shoulders and hips lie on the head, so their torso-relative limbs are 2-3x a conventional
    figure's).
    """

    tadpole: float = 0.07
    transitional: float = 0.05
    conventional: float = 0.88


class StyleWeights(Weights):
    """Stick figures have both shoulder (and both hip) keypoints on the spine, so they pull the shoulder- and
    hip-width medians towards 0; none of the three real characters is one (char1 and char3 are outlined or
    coloured regions, char2 draws its limbs as lines but its body as a region)."""

    stick: float = 0.15
    hollow: float = 0.55
    solid: float = 0.3


class MediumWeights(Weights):
    crayon: float = 0.35
    marker: float = 0.35
    pencil: float = 0.15
    pen: float = 0.15


class PaperWeights(Weights):
    plain: float = 0.62
    lined: float = 0.2
    graph: float = 0.1
    colored: float = 0.08


class TableWeights(Weights):
    wood: float = 0.5
    solid: float = 0.38
    #: A white or near-white desk: low contrast against the sheet (issue 20: a card on a white desk).
    white: float = 0.12


class FramingWeights(Weights):
    """How the phone framed the page: the whole sheet on a table, the sheet filling the frame, or a crop."""

    whole_page: float = 0.45
    page_fills_frame: float = 0.3
    close_crop: float = 0.13
    #: An index card or a small sheet (aspect 1.6), whole in the photo, always on a white desk (issue 20).
    card_on_desk: float = 0.12


class ArmPoseWeights(Weights):
    """How the arms are held (angle from hanging down: down 20-50, out 65-110, up 115-160 degrees). The real
    characters hold them out or up (shoulder angles 61-121 degrees, median 83, on char1 and char2): the
    AnimatedDrawings demo asks for arms held away from the body (paper, Figure Segmentation)."""

    down: float = 0.2
    out: float = 0.55
    up: float = 0.25


class ProportionConfig(StrictModel):
    """Conventional figures' proportions relative to the torso T (mid-shoulder to mid-hip), each drawn uniformly
    from a (low, high) range. Calibrated (issue 20) with ``amateur-drawings data compare`` against the medians over
    178k real annotations of the Amateur Drawings dataset (mined by a third party from the released annotations;
    ``amateur_drawings/sample_data/real_dataset_medians.yaml``): upper arm 0.402, forearm 0.423, thigh 0.485, shin
    0.516, shoulder width 0.753, hip width 0.448, nose to left shoulder 0.943 torsos. Before, the ranges were tuned
    on char1 and char2 alone and gave shoulders x1.34, hips x1.71 and limbs 8-17% long against those medians
    (figure plans, ``tests/amateur_drawings/test_synth_calibration.py``). The ranges stay wide: the real set holds
    tadpoles, candy corns (char3: shoulders 1.8 T apart) and stick figures."""

    #: Whole arm (shoulder to wrist, along the limb) / T; real medians 0.402 + 0.423 (char1 0.74, char2 1.01).
    arm_length: tuple[float, float] = (0.56, 0.98)
    #: Upper arm share of the arm; real 0.402 / (0.402 + 0.423) = 0.49 (char1 0.49, char2 0.47).
    upper_arm_share: tuple[float, float] = (0.43, 0.54)
    #: Hip to ankle (along the leg) / T; real medians 0.485 + 0.516 (char1 1.01, char2 1.14).
    leg_length: tuple[float, float] = (0.66, 1.1)
    #: Shoulder keypoint to shoulder keypoint / T; real median 0.753 (char1 1.17, char2 0.57).
    shoulder_width: tuple[float, float] = (0.41, 0.97)
    #: Hip keypoint to hip keypoint / T; real median 0.448 (char1 0.88, char2 0.41).
    hip_width: tuple[float, float] = (0.22, 0.62)
    #: Head's vertical radius / T: the nose sits near the head's centre, so this sets nose to left shoulder
    #: (real median 0.943 T; 0.90 with these ranges on figure plans) together with the shoulder width.
    head_radius: tuple[float, float] = (0.42, 0.66)
    #: Limb thickness (hollow and solid styles) / T: char1's arms and legs are 0.35-0.45 T thick; char2 draws its
    #: limbs as lines (stick style); the range spans the two.
    arm_width: tuple[float, float] = (0.14, 0.36)
    leg_width: tuple[float, float] = (0.16, 0.42)


class FigureConfig(StrictModel):
    schema_weights: SchemaWeights = SchemaWeights()
    style_weights: StyleWeights = StyleWeights()
    proportions: ProportionConfig = ProportionConfig()
    arm_pose_weights: ArmPoseWeights = ArmPoseWeights()
    #: Standard deviation of the elbow bend; real arms are nearly straight (elbow angles 175-180 degrees on
    #: char1 and char2, 140 on AnimatedDrawings' example char4).
    elbow_bend_sd_deg: float = Field(default=12.0, ge=0.0, le=90.0)
    #: Figure height as a fraction of the page height: mostly large, sometimes small.
    large_height_fraction: tuple[float, float] = (0.55, 0.85)
    small_height_fraction: tuple[float, float] = (0.22, 0.4)
    small_figure_prob: float = _probability(0.2)
    #: Several figures on one page (issue 20: real uploads often hold two); the first one is drawn largest.
    second_figure_prob: float = _probability(0.2)
    #: The second figure is drawn with the first one's medium (otherwise one is drawn afresh).
    second_figure_same_medium_prob: float = _probability(0.7)
    #: Legs spread wide (12-30 degrees each) rather than nearly parallel.
    legs_apart_prob: float = _probability(0.3)
    #: Relative left/right difference of limb lengths, angles and widths (children's figures are asymmetric).
    asymmetry: float = Field(default=0.15, ge=0.0, le=0.5)
    #: Each arm picks its own pose with this probability, otherwise it mirrors the other arm.
    independent_arm_pose_prob: float = _probability(0.4)
    # Parts that children often leave out (paper, Background; Cox 2013).
    missing_arms_prob: float = _probability(0.06)
    missing_hands_prob: float = _probability(0.35)
    missing_feet_prob: float = _probability(0.3)
    #: A neck between head and torso (char2 has one, 0.25 torsos long; char1 and char3 do not).
    neck_prob: float = _probability(0.4)
    fingers_prob: float = _probability(0.3)
    hair_prob: float = _probability(0.6)
    eyes_prob: float = _probability(0.97)
    smile_prob: float = _probability(0.8)
    nose_prob: float = _probability(0.35)
    buttons_prob: float = _probability(0.2)
    dress_prob: float = _probability(0.2)
    #: Feet drawn pointing to the side while the body faces forward (paper, Background: twisted perspective).
    twisted_perspective_prob: float = _probability(0.45)
    # Non-human additions that turn the figure into a cat, a bear, a king... (paper, Background; Kellogg 1969).
    animal_ears_prob: float = _probability(0.07)
    crown_prob: float = _probability(0.05)
    hat_prob: float = _probability(0.07)
    tail_prob: float = _probability(0.05)
    # The segmentation failure modes of the paper's Method (Figure Segmentation).
    open_outline_prob: float = _probability(0.3)  # per hollow/solid-outlined figure
    limb_touching_body_prob: float = _probability(0.1)
    detached_limb_prob: float = _probability(0.08)
    #: Hollow figures whose limb outlines stop at the body rather than crossing it.
    limbs_clipped_by_body_prob: float = _probability(0.75)
    #: Solid figures that also get an outline in a darker pen or marker.
    solid_outline_prob: float = _probability(0.55)
    #: Parts coloured in different colours (otherwise one colour for the whole figure).
    multicolor_prob: float = _probability(0.55)


class StrokeConfig(StrictModel):
    medium_weights: MediumWeights = MediumWeights()
    #: Low-frequency hand wobble, in page pixels at a 512-px page (scaled with the page).
    wobble_px: float = Field(default=2.0, ge=0.0)
    #: Closed loops that overshoot their start (the rest stop short of it, leaving a small gap).
    loop_overshoot_prob: float = _probability(0.6)
    #: Line ends that run past their end point.
    overshoot_prob: float = _probability(0.3)
    #: Pen lifts: a stroke broken into two with a small gap.
    pen_lift_prob: float = _probability(0.12)
    #: Pencil and pen pages drawn faintly (a hard pencil, a light ballpoint): every stroke's darkness times
    #: ``faint_strength`` (issue 20: thin faint strokes the detector must still find).
    faint_prob: float = _probability(0.35)
    faint_strength: tuple[float, float] = (0.3, 0.65)


class PageConfig(StrictModel):
    paper_weights: PaperWeights = PaperWeights()
    landscape_prob: float = _probability(0.3)
    eraser_marks_prob: float = _probability(0.25)
    smudge_prob: float = _probability(0.2)
    #: Probability that the page holds a scene at all; each element then has its own probability.
    scene_prob: float = _probability(0.55)
    sun_prob: float = _probability(0.45)
    house_prob: float = _probability(0.25)
    tree_prob: float = _probability(0.3)
    grass_prob: float = _probability(0.4)
    clouds_prob: float = _probability(0.35)
    text_prob: float = _probability(0.3)
    #: Probability that the ground line or grass runs through the figure's feet.
    scene_touches_figure_prob: float = _probability(0.3)
    #: Other drawn things as large as the figure beside it (a ball, a house, a tree, an animal, a scribble, a
    #: name in big letters), often in other colours (issue 20); 1-3 of them, 0.5-1.1 times the figure's height.
    objects_prob: float = _probability(0.4)
    #: Hard negatives (issue 20: the page must never be taken for the figure): pages with no figure at all, either
    #: blank (the paper alone, with its rules, eraser marks and smudges) or of scenery only (a scene and 1-3 drawn
    #: objects as large as a figure would be, anywhere on the sheet). Decided by a random stream of their own
    #: (``[seed, index, 2]``), so turning them on replaces some pages and leaves every other page as it was. Off by
    #: default (the generator's other users expect a figure on every page); ``models build`` turns them on
    #: (``configs/models_build/default.yaml``).
    blank_page_prob: float = _probability(0.0)
    scenery_page_prob: float = _probability(0.0)

    @model_validator(mode="after")
    def _negatives_fit(self) -> "PageConfig":
        if self.blank_page_prob + self.scenery_page_prob > 1.0:
            raise ValueError(f"blank_page_prob + scenery_page_prob must be at most 1, got "
                             f"{self.blank_page_prob} + {self.scenery_page_prob}")
        return self

    def negative_kind(self, rng: np.random.Generator) -> str | None:
        """``"blank"``, ``"scenery"`` or None (a page with figures), drawn from ``rng`` only when negatives are on."""
        if self.blank_page_prob + self.scenery_page_prob <= 0.0:
            return None
        draw = rng.random()
        if draw < self.blank_page_prob:
            return "blank"
        return "scenery" if draw < self.blank_page_prob + self.scenery_page_prob else None


class PhotoConfig(StrictModel):
    image_long_side_px: int = Field(default=512, ge=64, le=4096)
    #: Long side / short side of the photo, one picked per image.
    aspect_ratios: tuple[float, ...] = (4 / 3, 4 / 3, 3 / 2, 1.0, 16 / 9)
    #: The phone is held the way the page lies (portrait page, portrait photo) ...
    orientation_follows_page_prob: float = _probability(0.8)
    #: ... otherwise it is held in portrait with this probability.
    portrait_prob: float = _probability(0.6)
    framing_weights: FramingWeights = FramingWeights()
    table_weights: TableWeights = TableWeights()
    perspective_prob: float = _probability(0.7)
    #: Largest corner displacement of the keystone warp, as a fraction of the page size.
    perspective_strength: float = Field(default=0.07, ge=0.0, le=0.3)
    rotation_prob: float = _probability(0.8)
    max_rotation_deg: float = Field(default=8.0, ge=0.0, le=45.0)
    #: Photos taken sideways or upside down (the figure is not upright in the image).
    rotation_90_prob: float = _probability(0.03)
    uneven_lighting_prob: float = _probability(0.75)
    color_cast_prob: float = _probability(0.6)
    #: A hard shadow of the phone, a hand or an arm across the page.
    shadow_prob: float = _probability(0.25)
    blur_prob: float = _probability(0.3)
    #: Of the blurred photos, the share with motion blur (the rest are out of focus).
    motion_blur_share: float = _probability(0.35)
    #: Unblurred photos that the phone over-sharpened (unsharp mask).
    sharpen_prob: float = _probability(0.3)
    noise_prob: float = _probability(0.6)
    jpeg_prob: float = _probability(0.5)
    jpeg_quality_range: tuple[int, int] = (30, 80)
    #: Quality of the saved file when the JPEG-artifact nuisance is off.
    clean_jpeg_quality: int = Field(default=95, ge=1, le=100)


class LabelNoiseConfig(StrictModel):
    """Edits that turn exact ground truth into "user-accepted" labels (paper, Amateur Drawing Dataset:
    35% of boxes, 20% of masks and 29% of skeletons were modified)."""

    bbox_rate: float = _probability(0.35)
    mask_rate: float = _probability(0.20)
    keypoints_rate: float = _probability(0.29)
    #: Standard deviation of each box side's shift, as a fraction of the box side.
    bbox_jitter_fraction: float = Field(default=0.08, ge=0.0, le=1.0)
    #: Shares of keypoint edits (given one happens): jitter, left/right swap, a joint dragged off the figure.
    keypoint_jitter_share: float = Field(default=0.6, ge=0.0)
    keypoint_swap_share: float = Field(default=0.3, ge=0.0)
    keypoint_displaced_share: float = Field(default=0.1, ge=0.0)
    #: Jitter standard deviation as a fraction of the box diagonal.
    keypoint_jitter_fraction: float = Field(default=0.04, ge=0.0, le=1.0)


class SynthConfig(StrictModel):
    figure: FigureConfig = FigureConfig()
    strokes: StrokeConfig = StrokeConfig()
    page: PageConfig = PageConfig()
    photo: PhotoConfig = PhotoConfig()
    label_noise: LabelNoiseConfig = LabelNoiseConfig()

    def config_hash(self) -> str:
        """Short stable hash of the resolved config (written beside every dataset)."""
        text = json.dumps(self.model_dump(mode="json"), sort_keys=True)
        return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]
