"""Writes ``docs/rig_rules.png``: the same scene frames posed by ``rig_rules: reference`` (AnimatedDrawings' own
poses) and ``rig_rules: drawn`` (this project's), side by side.

    python docs/rig_rules_figure.py

Rows: ``export_gif_example`` (char3, dab; the root moves on the frontal plane, where the reference's lateral sum
drifts once the actor turns; its arms take the neck's turn) and ``six_arms_example`` (dab on the six-armed stand-in
character, edited from char1, since the reference's char5 drawing is not shipped), where the reference lays each
side's three arms on one another; both at frame 285 of 339, where the two differ most (mean joint distance, from
tests/data/reference_poses/). Panels: the scene's 500 x 500 window cropped to the figures, posed by each rule set,
then both rigs over the faded reference frame.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from PIL import Image

from amateur_drawings.animate.reference_configs import REFERENCE_CONFIGS_DIR
from amateur_drawings.animate.scene import character_to_window, load_scene, render_scene

OUT = Path(__file__).with_name("rig_rules.png")
ROWS = [("export_gif_example", 285), ("six_arms_example", 285)]
COLOURS = {"reference": (220, 30, 30), "drawn": (30, 90, 230)}
BAND_PX = 30


def render(scene, frame: int, rules: str) -> tuple[np.ndarray, np.ndarray]:
    """The window frame over white, and the joints in window pixels."""
    clip = render_scene(scene, max_frames=frame + 1, rig_rules=rules)
    rgba = clip.frames[frame].astype(np.float32)
    alpha = rgba[..., 3:4] / 255.0
    image = np.round(rgba[..., :3] * alpha + 255.0 * (1.0 - alpha)).astype(np.uint8)
    character = scene.characters[0]
    skeleton = character.rigged.character.skeleton
    root = skeleton.positions[int(np.flatnonzero(skeleton.parents < 0)[0])]
    unit = float(max(character.rigged.character.width, character.rigged.character.height))
    joints, _ = character_to_window(clip.retargeted[0].joint_positions[frame], root, unit,
                                    character.plan.start_location, scene.config.view)
    return image, joints


def draw_rig(image: np.ndarray, skeleton, joints: np.ndarray, colour) -> None:
    points = np.round(joints * 16).astype(np.int32)
    for parent, child in skeleton.bones():
        cv2.line(image, tuple(map(int, points[parent])), tuple(map(int, points[child])), colour, 2, cv2.LINE_AA,
                 shift=4)


def with_band(image: np.ndarray, text: str) -> np.ndarray:
    band = np.full((BAND_PX, image.shape[1], 3), 255, np.uint8)
    cv2.putText(band, text, (6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([band, image], axis=0)


def main() -> None:
    rows = []
    for name, frame in ROWS:
        scene = load_scene(REFERENCE_CONFIGS_DIR / "mvc" / f"{name}.yaml", stand_ins=True)
        skeleton = scene.characters[0].rigged.character.skeleton
        rendered = {rules: render(scene, frame, rules) for rules in ("reference", "drawn")}
        both = np.round(255 - 0.25 * (255 - rendered["reference"][0].astype(np.float32))).astype(np.uint8)
        for rules, (_, joints) in rendered.items():
            draw_rig(both, skeleton, joints, COLOURS[rules])
        panels = [rendered["reference"][0], rendered["drawn"][0], both]
        ink = np.any(np.concatenate(panels, axis=1) < 250, axis=(1, 2))
        top, bottom = max(int(np.argmax(ink)) - 8, 0), min(len(ink) - int(np.argmax(ink[::-1])) + 8, len(ink))
        titles = [f"{name} frame {frame}: reference", "drawn", "rigs: reference red, drawn blue"]
        panels = [with_band(p[top:bottom], t) for p, t in zip(panels, titles)]
        gap = np.full((panels[0].shape[0], 4, 3), 128, np.uint8)
        rows.append(np.concatenate([panels[0], gap, panels[1], gap, panels[2]], axis=1))
    image = np.concatenate([np.pad(row, ((0, 4), (0, 0), (0, 0)), constant_values=128) for row in rows], axis=0)
    image = cv2.resize(image, (image.shape[1] * 3 // 4, image.shape[0] * 3 // 4), interpolation=cv2.INTER_AREA)
    # 128 colours: a twentieth of the truecolour file, and the figure reads the same.
    Image.fromarray(image).quantize(colors=128, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(
        OUT, optimize=True)
    print(f"wrote {OUT} ({image.shape[1]}x{image.shape[0]}, {OUT.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
