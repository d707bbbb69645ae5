"""Writes ``reference_poses.json``: the character joints the AnimatedDrawings reference itself draws, in window
pixels (to 0.01 px), for its seven example scenes that render to a file, every 10th frame.

    python tests/data/reference_poses/make_reference_poses.py --reference PATH/TO/AnimatedDrawings

``--reference`` is a checkout of the reference (the folder holding ``animated_drawings/`` and ``examples/``). Its
own ``Config``, ``Scene``, ``AnimatedDrawing`` (rig, retargeter, mesh and ARAP), ``Camera`` and
``get_projection_matrix`` run as they are, stepped the way its ``VideoRenderController`` steps them (as many
frames as the longest clip, ``update_transforms`` then ``progress_time`` by the first clip's frame time); after each
``update_transforms`` the rig's world joint positions go through its camera and perspective matrix to window pixels
(y down, as the written video is). Nothing is drawn: ``OpenGL`` is stubbed (the draw calls are never reached) and so
are numpy-2 incompatibilities (``np.bool8``; ``math.sqrt`` and ``int`` of a one-element array, in its quaternions
and ARAP). Needs scikit-image, shapely and scikit-learn (what the reference imports), in this project's Python
rather than the reference's 3.8.

What is not the reference's own input, and why: ``rokoko_motion_example``'s Rokoko capture (``jesse_dance.bvh``,
1.4 MB) is replaced by the project's Mixamo-named stand-in clip (``reference_configs/bvh/mixamo_style.bvh``), so the
test needs no file it does not ship. The six-armed and four-legged characters (char5, char6) are the reference's
own: their ``char_cfg.yaml`` (the skeleton, all a pose depends on) is stored in the JSON.

Not part of the test suite; ``test_reference_rig_rules_reproduce_the_references_joints`` in
tests/amateur_drawings/animate/test_animate_reference.py compares the project's ``rig_rules: reference`` poses
with this file. MIT-licensed outputs of MIT-licensed code and data (notice beside).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import types
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[3]
STAND_IN_BVH = ROOT / "amateur_drawings" / "sample_data" / "reference_configs" / "bvh" / "mixamo_style.bvh"
SCENES = ["export_gif_example", "export_mp4_example", "multiple_characters_example", "six_arms_example",
          "four_legs_example", "different_bvh_skeleton_example", "rokoko_motion_example"]
EVERY = 10


def install_stubs() -> None:
    np.bool8 = np.bool_  # type: ignore[attr-defined]
    opengl = types.ModuleType("OpenGL")
    opengl.GL = types.ModuleType("OpenGL.GL")  # type: ignore[attr-defined]
    opengl.GL.__getattr__ = lambda name: (lambda *args, **kwargs: 0)  # type: ignore[attr-defined]
    sys.modules["OpenGL"], sys.modules["OpenGL.GL"] = opengl, opengl.GL  # type: ignore[attr-defined]


def window_pixels(points: np.ndarray, view_matrix: np.ndarray, projection: np.ndarray, width: int,
                  height: int) -> np.ndarray:
    """World points ``(J, 3)`` -> window pixels ``(J, 2)``, y down (the reference flips the read-back frame)."""
    clip = np.concatenate([points, np.ones((len(points), 1))], axis=1) @ (projection @ view_matrix).T
    ndc = clip[:, :3] / clip[:, 3:4]
    return np.stack([(ndc[:, 0] + 1.0) / 2.0 * width, (1.0 - ndc[:, 1]) / 2.0 * height], axis=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", required=True, type=Path, help="the reference's checkout")
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("reference_poses.json"))
    args = parser.parse_args()
    reference = args.reference.resolve()
    sys.path.insert(0, str(reference))
    install_stubs()
    os.chdir(reference)  # the reference resolves its example paths from here
    import animated_drawings.model.arap as arap
    import animated_drawings.model.quaternions as quaternions
    from animated_drawings.config import Config
    from animated_drawings.model.animated_drawing import AnimatedDrawing
    from animated_drawings.model.camera import Camera
    from animated_drawings.model.scene import Scene
    from animated_drawings.view.utils import get_projection_matrix

    quaternions.math = types.SimpleNamespace(sqrt=lambda v: math.sqrt(float(np.asarray(v).reshape(-1)[0])))
    arap.int = lambda v: int(np.asarray(v).reshape(-1)[0])  # type: ignore[attr-defined]
    out: dict = {"every_nth_frame": EVERY, "scenes": {}}
    for name in SCENES:
        scene_file = f"examples/config/mvc/{name}.yaml"
        config = Config(scene_file)
        entries = yaml.safe_load((reference / scene_file).read_text())["scene"]["ANIMATED_CHARACTERS"]
        for _, _, motion_cfg in config.scene.animated_characters:
            if Path(motion_cfg.bvh_p).name == "jesse_dance.bvh":
                motion_cfg.bvh_p = STAND_IN_BVH
        scene = Scene(config.scene)
        characters = [child for child in scene.get_children() if isinstance(child, AnimatedDrawing)]
        frames = max(c.retargeter.bvh.frame_max_num for c in characters)
        delta_t = characters[0].retargeter.bvh.frame_time
        width, height = config.view.window_dimensions
        camera = Camera(config.view.camera_pos, config.view.camera_fwd)
        view_matrix = np.linalg.inv(camera.get_world_transform())
        projection = get_projection_matrix(width, height)
        records = [{"character_cfg": entry["character_cfg"], "motion_cfg": entry["motion_cfg"],
                    "retarget_cfg": entry["retarget_cfg"],
                    "char_cfg": yaml.safe_load((reference / entry["character_cfg"]).read_text()),
                    "joint_names": list(c.rig.root_joint.get_chain_joint_names()), "bvh_frames": [],
                    "joints_px": []} for entry, c in zip(entries, characters)]
        for frame in range(frames):
            scene.update_transforms()
            if frame % EVERY == 0:
                for record, character in zip(records, characters):
                    world = np.asarray(character.rig.root_joint.get_chain_worldspace_positions()).reshape(-1, 3)
                    pixels = window_pixels(world, view_matrix, projection, width, height)
                    bvh = character.retargeter.bvh
                    record["bvh_frames"].append(min(int(round(character.get_time() / bvh.frame_time)),
                                                    bvh.frame_max_num - 1))
                    record["joints_px"].append([[round(float(x), 2), round(float(y), 2)] for x, y in pixels])
            scene.progress_time(delta_t)
        out["scenes"][name] = {"window_wh": [width, height], "frames": frames, "frame_time_s": delta_t,
                               "characters": records}
        print(name, frames, "frames,", len(records), "character(s)")
    args.out.write_text(json.dumps(out, separators=(",", ":")) + "\n", encoding="utf-8")
    print(f"wrote {args.out} ({args.out.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
