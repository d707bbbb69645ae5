"""Retargeting: bone lengths kept, plane choice by PCA, joint mapping from standard names, facing, resampling."""

from __future__ import annotations

import numpy as np
import pytest

from amateur_drawings.animate.animation import builtin_motions
from amateur_drawings.animate.bvh import load_bvh, parse_bvh
from amateur_drawings.animate.character import load_character
from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.retarget import prepare_motion, project, resample_indices, retarget
from amateur_drawings.animate.retarget_config import auto_config, builtin_configs, config_for_motion

# A Y-up actor facing +Z (its left is +X), in Rokoko-style names (Thigh / Shin).
_JOINTS = [  # name, parent, offset
    ("Hips", None, (0, 90, 0)),
    ("Spine", "Hips", (0, 20, 0)), ("Neck", "Spine", (0, 25, 0)), ("Head", "Neck", (0, 10, 0)),
    ("LeftArm", "Spine", (18, 20, 0)), ("LeftForeArm", "LeftArm", (0, -28, 0)), ("LeftHand", "LeftForeArm", (0, -25, 0)),
    ("RightArm", "Spine", (-18, 20, 0)), ("RightForeArm", "RightArm", (0, -28, 0)), ("RightHand", "RightForeArm", (0, -25, 0)),
    ("LeftThigh", "Hips", (10, 0, 0)), ("LeftShin", "LeftThigh", (0, -42, 0)), ("LeftFoot", "LeftShin", (0, -42, 0)),
    ("RightThigh", "Hips", (-10, 0, 0)), ("RightShin", "RightThigh", (0, -42, 0)), ("RightFoot", "RightShin", (0, -42, 0)),
]


def synthetic_bvh(kind: str, frames: int = 60, prefix: str = "") -> str:
    """A walk (limbs swing about the lateral X axis, root moves along +Z) or jumping jacks (limbs swing about the
    forward Z axis, out to the sides)."""
    children: dict = {}
    for name, parent, _ in _JOINTS:
        children.setdefault(parent, []).append(name)
    offsets = {name: offset for name, _, offset in _JOINTS}
    lines = ["HIERARCHY"]

    def write(name: str, depth: int) -> None:
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if depth == 0 else 'JOINT'} {prefix}{name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {' '.join(str(v) for v in offsets[name])}")
        channels = "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation" if depth == 0 else "3 Zrotation Xrotation Yrotation"
        lines.append(f"{pad}  CHANNELS {channels}")
        for child in children.get(name, []):
            write(child, depth + 1)
        if name not in children:
            lines.append(f"{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 -5 0\n{pad}  }}")
        lines.append(f"{pad}}}")

    write("Hips", 0)
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.0333333"]
    order = [name for name, _, _ in _JOINTS]
    # Depth-first order of the file, to lay the channels out.
    file_order = []

    def collect(name: str) -> None:
        file_order.append(name)
        for child in children.get(name, []):
            collect(child)

    collect("Hips")
    assert set(file_order) == set(order)
    for f in range(frames):
        phase = np.sin(2 * np.pi * f / 30)
        swing = {}
        if kind == "walk":
            for side, sign in (("Left", 1), ("Right", -1)):
                swing[f"{side}Thigh"] = (0, 30 * sign * phase, 0)  # (Z, X, Y) rotation
                swing[f"{side}Shin"] = (0, 20 + 20 * sign * phase, 0)
                swing[f"{side}Arm"] = (0, -25 * sign * phase, 0)
            root = (0, 90, 1.0 * f)
        else:
            spread = 0.5 * (1 - np.cos(2 * np.pi * f / 30))
            for side, sign in (("Left", 1), ("Right", -1)):
                swing[f"{side}Arm"] = (sign * 150 * spread, 0, 0)
                swing[f"{side}Thigh"] = (sign * 25 * spread, 0, 0)
            root = (0, 90 + 5 * spread, 0)
        values = []
        for name in file_order:
            if name == "Hips":
                values += [*root, 0, 0, 0]
            else:
                values += list(swing.get(name, (0, 0, 0)))
        lines.append(" ".join(f"{v:.4f}" for v in values))
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def char1(sample_data_dir):
    return load_character(sample_data_dir / "characters" / "char1")


def planes_of(text: str):
    motion = parse_bvh(text, source="synthetic.bvh")
    prepared = prepare_motion(motion, config_for_motion(motion))
    return prepared


def test_walk_projects_legs_sagittal_and_jumping_jacks_frontal(char1):
    walk = planes_of(synthetic_bvh("walk"))
    result = retarget(walk, char1.skeleton)
    assert result.planes["legs"] == "sagittal" and result.planes["trunk"] == "frontal"
    jacks = planes_of(synthetic_bvh("jacks"))
    result = retarget(jacks, char1.skeleton)
    assert result.planes["legs"] == "frontal" and result.planes["arms"] == "frontal"
    # Single-plane mode uses one plane for trunk and limbs.
    single = retarget(walk, char1.skeleton, projection="single")
    assert single.planes["legs"] == single.planes["arms"] == single.planes["trunk"]


@pytest.mark.parametrize("name, arms, legs", [
    # Zombie arms reach forward at the viewer: frontal foreshortened them into short bones folding over the chest.
    ("zombie", "sagittal", "sagittal"),
    ("jumping_jacks", "frontal", "frontal"),
    ("dab", "frontal", "frontal"),
    ("wave_hello", "frontal", "frontal"),
])
def test_shared_clips_choose_the_plane_their_limbs_move_in(char1, name, arms, legs):
    motion = load_bvh(builtin_motions()[name])
    result = retarget(prepare_motion(motion, config_for_motion(motion)), char1.skeleton)
    assert (result.planes["arms"], result.planes["legs"]) == (arms, legs)


def test_zombie_arms_keep_their_length_on_screen(char1):
    # Sagittal arms reaching forward project almost at full length; frontal ones shrank to a fraction.
    motion = load_bvh(builtin_motions()["zombie"])
    prepared = prepare_motion(motion, config_for_motion(motion))
    planes = retarget(prepared, char1.skeleton).planes
    for start, end in (prepared.config.bones[joint] for joint in ("left_hand", "right_hand")):
        segment = prepared.positions[:, prepared.joints([end])[0]] - prepared.positions[:, prepared.joints([start])[0]]
        on_screen = np.linalg.norm(project(segment, planes["arms"], 1.0), axis=1) / np.linalg.norm(segment, axis=1)
        assert np.median(on_screen) > 0.9


def test_retargeting_keeps_the_drawings_bone_lengths(char1):
    motion = load_bvh(builtin_motions()["zombie"])
    result = retarget(prepare_motion(motion, config_for_motion(motion)), char1.skeleton)
    skeleton = char1.skeleton
    for parent, child in skeleton.bones():
        rest = np.linalg.norm(skeleton.positions[child] - skeleton.positions[parent])
        lengths = np.linalg.norm(result.joint_positions[:, child] - result.joint_positions[:, parent], axis=1)
        np.testing.assert_allclose(lengths, rest, atol=1e-6, err_msg=skeleton.names[child])


def test_walk_moves_the_way_the_character_faces(char1):
    prepared = planes_of(synthetic_bvh("walk"))
    root = char1.skeleton.index("root")
    right = retarget(prepared, char1.skeleton, facing="right").joint_positions[:, root, 0]
    left = retarget(prepared, char1.skeleton, facing="left").joint_positions[:, root, 0]
    assert right[-1] > right[0] + 20 and left[-1] < left[0] - 20
    # The actor walks 59 units on 84-unit legs: the character by the same share of its own leg length.
    expected = 59.0 * char1.skeleton.leg_length_px() / 84.0
    assert right[-1] - right[0] == pytest.approx(expected, rel=0.02)
    assert retarget(prepared, char1.skeleton).facing == "right"  # a frontal drawing moves right, as in the paper


def test_standard_names_map_automatically():
    motion = parse_bvh(synthetic_bvh("walk", frames=4, prefix="mixamorig:"))
    config = auto_config(motion)
    assert config.bones["left_knee"] == ("LeftThigh", "LeftShin")
    assert config.bones["torso"] == ("Hips", "Spine") and config.bones["neck"] == ("Spine", "Head")
    for name, shipped in builtin_configs().items():
        clip = next(p for p in builtin_motions().values() if p.parent.name == name)
        derived = auto_config(load_bvh(clip))
        assert derived.bones == shipped.bones, name
        assert config_for_motion(load_bvh(clip)).name == name


def test_the_stored_plans_of_the_shipped_configs_are_current_and_what_validation_gives():
    """configs/plans.json (read without pydantic) holds, per shipped config, its file's hash, its joints and the plan
    validating the YAML gives; after editing a shipped config, rewrite it:
    python -c 'from amateur_drawings.animate.retarget_config import write_shipped_plans; write_shipped_plans()'."""
    import hashlib
    from dataclasses import asdict

    from amateur_drawings.animate.retarget_config import load_retarget_config, shipped_config_joints
    from amateur_drawings.animate.retarget_plan import CONFIG_DIR, plan_from_config, shipped_plans

    stored = shipped_plans()
    paths = sorted(CONFIG_DIR.glob("*.yaml"))
    assert sorted(stored) == [path.name for path in paths]
    for path in paths:
        digest, joints, plan = stored[path.name]
        assert digest == hashlib.sha256(path.read_bytes()).hexdigest(), f"{path.name} changed: rewrite plans.json"
        config = load_retarget_config(path)
        assert joints == frozenset(shipped_config_joints(config))
        assert asdict(plan) == asdict(plan_from_config(config))
        assert all(isinstance(pair, tuple) for pair in plan.bones.values())  # tuples again, as validation gives


def test_a_stale_or_missing_stored_plan_is_validated_from_its_yaml(tmp_path, monkeypatch):
    import json
    from dataclasses import asdict

    from amateur_drawings.animate import retarget_plan

    motion = load_bvh(builtin_motions()["dab"])
    expected = asdict(retarget_plan.plan_from_config(config_for_motion(motion)))
    stale = json.loads(retarget_plan.SHIPPED_PLANS_FILE.read_text())
    for entry in stale["configs"].values():
        entry["sha256"] = "0" * 64
        entry["plan"]["name"] = "stale"
    for content in (json.dumps(stale), "{not json"):
        (tmp_path / "plans.json").write_text(content)
        monkeypatch.setattr(retarget_plan, "SHIPPED_PLANS_FILE", tmp_path / "plans.json")
        retarget_plan.shipped_plans.cache_clear()
        try:
            assert asdict(retarget_plan.default_plan(motion)) == expected
        finally:
            retarget_plan.shipped_plans.cache_clear()


def test_unmappable_skeleton_names_what_is_missing():
    text = synthetic_bvh("walk", frames=2).replace("LeftShin", "Foo")
    with pytest.raises(AnimationError, match="left lower leg"):
        config_for_motion(parse_bvh(text, source="odd.bvh"))


def test_resampling_keeps_playback_speed():
    # 120 Hz capture -> 25 frames/s output: every 4.8th source frame, as long in seconds as the capture.
    indices = resample_indices(1200, 1 / 120, 25.0)
    assert len(indices) == 250
    assert indices[25] == 120 and indices[-1] <= 1199
    assert len(resample_indices(1200, 1 / 120, 25.0, max_frames=10)) == 10


def test_a_profile_drawing_moves_the_way_it_faces(char1):
    from amateur_drawings.animate.rig_rules import facing_of

    positions = char1.skeleton.positions.copy()
    index = char1.skeleton.index
    # Squeeze the shoulders together and put the head well left of the chest: a figure drawn facing left.
    for side in ("left", "right"):
        positions[index(f"{side}_shoulder"), 0] = positions[index("torso"), 0] + (5 if side == "left" else -5)
    positions[index("neck"), 0] = positions[index("torso"), 0] - 60
    profile = char1.skeleton.with_positions(positions)
    assert facing_of(profile) == "left" and facing_of(char1.skeleton) == "right"
    prepared = planes_of(synthetic_bvh("walk"))
    root = retarget(prepared, profile).joint_positions[:, profile.index("root"), 0]
    assert root[-1] < root[0] - 20


def test_limb_groups_are_chains_and_a_flat_joint_list_fails_at_load(tmp_path):
    from amateur_drawings.animate.retarget_config import load_retarget_config
    from amateur_drawings.animate.retarget_plan import CONFIG_DIR

    shipped = load_retarget_config(CONFIG_DIR / "fair1.yaml")
    assert shipped.upper_limbs[0] == ("LeftArm", "LeftForeArm", "LeftHand")  # root (shoulder) first
    flat = (CONFIG_DIR / "fair1.yaml").read_text().replace(
        "upper_limbs: [[LeftArm, LeftForeArm, LeftHand], [RightArm, RightForeArm, RightHand]]",
        "upper_limbs: [LeftArm, LeftForeArm, LeftHand, RightArm, RightForeArm, RightHand]")
    (tmp_path / "flat.yaml").write_text(flat)
    with pytest.raises(AnimationError, match="flat.yaml.*upper_limbs"):
        load_retarget_config(tmp_path / "flat.yaml")
