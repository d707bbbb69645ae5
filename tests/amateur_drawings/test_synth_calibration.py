"""The default generator's figures are proportioned like the real dataset (the medians over 178k real annotations
quoted in issue 20, amateur_drawings/sample_data/real_dataset_medians.yaml), within 25% each.

Measured on figure plans (keypoints before any ink), so that the check is fast; `data compare` does the same on
rendered sets (docs/results/synthetic_data.md).
"""

from __future__ import annotations

import numpy as np

from amateur_drawings.dataset_tools.character_coco import characters_to_coco
from amateur_drawings.coco import CocoDataset
from amateur_drawings.dataset_tools.proportions import MATCH_TOLERANCE, keypoint_statistics, load_medians, measure
from amateur_drawings.sample_data import SAMPLE_DATA_DIR
from amateur_drawings.synth.config import FigureConfig
from amateur_drawings.synth.figure import plan_figure

PROPORTIONS = ("upper_arm", "forearm", "thigh", "shin", "shoulder_width", "hip_width", "nose_to_mid_shoulder")
MEDIANS = SAMPLE_DATA_DIR / "real_dataset_medians.yaml"


def _plan_statistics(config: FigureConfig, num: int = 400, seed: int = 11) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    keypoints = []
    for _ in range(num):
        schema, style = config.schema_weights.sample(rng), config.style_weights.sample(rng)
        plan = plan_figure(rng, config, schema, style, center_x=256.0, top_y=40.0, height=400.0, unit=1.0)
        keypoints.append(plan.keypoints)
    values = keypoint_statistics(np.stack(keypoints))
    return {key: v[np.isfinite(v)] for key, v in values.items()}


def test_default_figures_match_the_real_dataset_s_medians():
    real, _, count = load_medians(MEDIANS)
    assert count == 178166 and len(real) == 7
    synth = _plan_statistics(FigureConfig())
    for key, median in real.items():
        ratio = np.median(synth[key]) / median[0]
        assert abs(np.log(ratio)) <= np.log(1 + MATCH_TOLERANCE), (key, ratio)
    # The spread stays wide: the real set holds tadpoles, candy corns and stick figures.
    for key in ("upper_arm", "thigh", "shoulder_width"):
        p10, p90 = np.percentile(synth[key], [10, 90])
        assert p90 / max(p10, 1e-6) > 2.0, (key, p10, p90)


def test_the_previous_calibration_was_off_the_real_dataset():
    """The check can fail: the ranges tuned on char1 and char2 alone (before issue 20) put shoulders and hips far
    too wide against the real dataset's medians."""
    real, _, _ = load_medians(MEDIANS)
    old = FigureConfig(proportions={"arm_length": (0.6, 1.05), "upper_arm_share": (0.42, 0.53),
                                    "leg_length": (0.7, 1.15), "shoulder_width": (0.55, 1.25),
                                    "hip_width": (0.42, 1.05), "head_radius": (0.34, 0.56)})
    synth = _plan_statistics(old, num=300)
    assert np.median(synth["hip_width"]) / real["hip_width"][0] > 1.25
    assert np.median(synth["shoulder_width"]) / real["shoulder_width"][0] > 1.25


def test_long_limbed_figures_do_not_match(sample_data_dir):
    """The check can fail: with the old schema mix and limbs about as long as before the calibration (limbs
    1.4-2x too long, docs/results/synthetic_data.md), the medians are far off."""
    folders = [sample_data_dir / "characters" / name for name in ("char1", "char2")]
    real = measure(CocoDataset.from_dict(characters_to_coco(folders)))
    old = FigureConfig(schema_weights={"tadpole": 0.2, "transitional": 0.1, "conventional": 0.7},
                       proportions={"arm_length": (1.1, 1.7), "leg_length": (1.7, 2.4)})
    synth = _plan_statistics(old, num=200)
    assert np.median(synth["thigh"]) / np.median(real["thigh"]) > 1.5
    assert np.median(synth["upper_arm"]) / np.median(real["upper_arm"]) > 1.3


def test_variety_is_kept():
    """Tadpoles, transitional figures and stick figures are still drawn, with their own (long-limbed) proportions."""
    config = FigureConfig()
    rng = np.random.default_rng(5)
    schemas = [config.schema_weights.sample(rng) for _ in range(2000)]
    styles = [config.style_weights.sample(rng) for _ in range(2000)]
    assert 0.04 < schemas.count("tadpole") / 2000 < 0.1 and schemas.count("transitional") > 50
    assert 0.1 < styles.count("stick") / 2000 < 0.2
    tadpole = plan_figure(rng, config, "tadpole", "hollow", 256.0, 40.0, 400.0, 1.0)
    assert tadpole.torso is None and "torso" in tadpole.missing_parts
