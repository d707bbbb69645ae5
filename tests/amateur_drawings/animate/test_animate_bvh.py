"""BVH parsing and forward kinematics: known joint positions, real-world syntax variants, clear errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from amateur_drawings.animate.animation import builtin_motions
from amateur_drawings.animate.bvh import (
    detect_units, detect_up_axis, load_bvh, parse_bvh, up_axis_rotation,
)
from amateur_drawings.animate.errors import BvhError

ARM = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT {prefix}Shoulder
\t{
\t\tOFFSET   1.0\t0.0  0.0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tJOINT {prefix}Elbow
\t\t{
\t\t\tOFFSET 2 0 0
\t\t\tCHANNELS 4 Xposition Zrotation Yrotation Xrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 3 0 0
\t\t\t}
\t\t}
\t}
}
MOTION
Frames: 2
Frame {time_label}: 0.5
0 0 0  0 0 0   0 0 0   2 0 0 0
10 20 30  90 0 0   0 0 0   2 90 0 0
"""


def arm_bvh(prefix: str = "", time_label: str = "Time") -> str:
    return ARM.replace("{prefix}", prefix).replace("{time_label}", time_label)


def test_forward_kinematics_on_known_joints():
    motion = parse_bvh(arm_bvh())
    assert motion.joint_names == ("Hips", "Shoulder", "Elbow", "Elbow_end")
    assert motion.frame_time_s == 0.5 and motion.num_frames == 2
    positions = motion.world_positions()
    # Frame 0: no rotation; the elbow's Xposition channel (2) replaces its OFFSET x (2).
    np.testing.assert_allclose(positions[0], [[0, 0, 0], [1, 0, 0], [3, 0, 0], [6, 0, 0]], atol=1e-9)
    # Frame 1: root at (10, 20, 30) turned 90 degrees about Z (x -> y); the elbow turns another 90 about Z.
    expected = np.array([[10, 20, 30], [10, 21, 30], [10, 23, 30], [7, 23, 30]], dtype=float)
    np.testing.assert_allclose(positions[1], expected, atol=1e-9)


def test_channel_order_is_respected():
    # Rz then Rx (column vectors: R = Rz @ Rx) differs from Rx then Rz for the same angles.
    def one_joint(order: str) -> np.ndarray:
        text = (f"HIERARCHY\nROOT A\n{{\nOFFSET 0 0 0\nCHANNELS 3 {order}\nJOINT B\n{{\nOFFSET 0 1 0\n}}\n}}\n"
                "MOTION\nFrames: 1\nFrame Time: 0.1\n90 90 0\n")
        return parse_bvh(text).world_positions()[0, 1]

    zx = one_joint("Zrotation Xrotation Yrotation")  # Rz(90) @ Rx(90) @ (0,1,0) = Rz(90) (0,0,1) = (0,0,1)
    xz = one_joint("Xrotation Zrotation Yrotation")  # Rx(90) @ Rz(90) @ (0,1,0) = Rx(90) (-1,0,0) = (-1,0,0)
    np.testing.assert_allclose(zx, [0, 0, 1], atol=1e-9)
    np.testing.assert_allclose(xz, [-1, 0, 0], atol=1e-9)


def test_namespace_prefixes_and_frame_time_spelling():
    motion = parse_bvh(arm_bvh(prefix="mixamorig:", time_label="Time "))
    assert motion.joint_names[1] == "Shoulder"
    assert motion.raw_joint_names[1] == "mixamorig:Shoulder"
    assert motion.joint_index("mixamorig:Elbow") == motion.joint_index("Elbow") == 2


@pytest.mark.parametrize("name", sorted(builtin_motions()))
def test_shared_clips_parse(name):
    motion = load_bvh(builtin_motions()[name])
    positions = motion.world_positions()
    assert positions.shape == (motion.num_frames, len(motion.joint_names), 3)
    assert np.isfinite(positions).all()
    # Bones are rigid: the head stays at its rest distance from the neck's parent chain in every frame.
    head = motion.joint_index("Head")
    parent = int(motion.parents[head])
    lengths = np.linalg.norm(positions[:, head] - positions[:, parent], axis=1)
    np.testing.assert_allclose(lengths, np.linalg.norm(motion.offsets[head]), rtol=1e-9)


def test_builtin_motions_are_the_shared_ones(sample_data_dir):
    shared = sorted(p.stem for p in (sample_data_dir / "motions").rglob("*.bvh"))
    assert sorted(builtin_motions()) == shared
    assert (next(iter(builtin_motions().values())).parents[1] / "LICENSE").is_file()


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda t: t.replace("MOTION", "MOTON"), "no MOTION section"),
        (lambda t: t.replace("HIERARCHY\n", "HIERARCH\n"), "expected 'HIERARCHY'"),
        (lambda t: t.replace("OFFSET 2 0 0", "OFFSET 2 x 0"), "must be a number"),
        (lambda t: t.replace("CHANNELS 3 Zrotation", "CHANNELS 3 Wrotation"), "unknown channel 'Wrotation'"),
        (lambda t: t.replace("Frames: 2", "Frames: 3"), "'Frames: 3' but 2 frame lines"),
        (lambda t: t.replace("2 90 0 0\n", "2 90 0\n"), "has 12 values"),
        (lambda t: t.replace("Frame Time: 0.5", "Frame Time: 0"), "must be positive"),
        (lambda t: t.rsplit("}", 1)[0].rsplit("}", 1)[0] + "\nMOTION" + t.split("MOTION", 1)[1], "closing"),
        (lambda t: t.replace("0 0 0  0 0 0   0 0 0   2 0 0 0", "0 0 0  0 0 0   0 0 0   2 0 0 nan"), "non-finite"),
    ],
)
def test_malformed_files_give_clear_errors(tmp_path, edit, message):
    path = tmp_path / "bad.bvh"
    path.write_text(edit(arm_bvh()))
    with pytest.raises(BvhError, match=message) as info:
        load_bvh(path)
    assert str(path) in str(info.value)


def test_missing_file_is_a_bvh_error(tmp_path):
    with pytest.raises(BvhError, match=r"nope\.bvh: BVH file not found$"):
        load_bvh(tmp_path / "nope.bvh")


# --- Block parsing, vectorised forward kinematics ----------------------------------------------------------------

def _per_joint_forward_kinematics(motion) -> np.ndarray:
    """Forward kinematics the obvious way: one joint at a time, matrices from the channels in file order."""
    def axis_rotation(axis: str, degrees: float) -> np.ndarray:
        c, s = np.cos(np.deg2rad(degrees)), np.sin(np.deg2rad(degrees))
        i = "XYZ".index(axis)
        j, k = (i + 1) % 3, (i + 2) % 3
        m = np.eye(3)
        m[j, j] = m[k, k] = c
        m[j, k], m[k, j] = -s, s
        return m

    out = np.zeros((motion.num_frames, len(motion.joint_names), 3))
    for f in range(motion.num_frames):
        rotations = []
        for joint, names in enumerate(motion.channels):
            local, translation = np.eye(3), motion.offsets[joint].copy()
            for offset, channel in enumerate(names):
                value = motion.frames[f, motion.channel_starts[joint] + offset]
                if channel.endswith("rotation"):
                    local = local @ axis_rotation(channel[0], value)
                else:
                    translation["XYZ".index(channel[0])] = value
            parent = int(motion.parents[joint])
            if parent < 0:
                rotations.append(local)
                out[f, joint] = translation
            else:
                rotations.append(rotations[parent] @ local)
                out[f, joint] = out[f, parent] + rotations[parent] @ translation
    return out


def test_vectorised_forward_kinematics_matches_per_joint_products(mixamo_style_path):
    for path in (mixamo_style_path, builtin_motions()["jumping_jacks"]):
        motion = load_bvh(path)
        every = slice(None, None, 7)
        np.testing.assert_allclose(motion.world_positions()[every], _per_joint_forward_kinematics(motion)[every],
                                   atol=1e-9)
    # Mixed channel orders in one file (ZXY root, YX elbow with a position channel) go through the same batches.
    motion = parse_bvh(arm_bvh())
    np.testing.assert_allclose(motion.world_positions(), _per_joint_forward_kinematics(motion), atol=1e-9)


def test_world_positions_are_cached_but_callers_get_copies():
    motion = parse_bvh(arm_bvh())
    first = motion.world_positions()
    first[:] = 0.0
    assert motion.world_positions()[1, 0, 0] == 10


def test_block_parse_accepts_crlf_tabs_and_blank_lines():
    text = arm_bvh().replace("\n10 20 30", "\n\n10\t20 30").replace("\n", "\r\n")
    motion = parse_bvh(text)
    np.testing.assert_allclose(motion.frames, parse_bvh(arm_bvh()).frames)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda t: t.replace("2 90 0 0\n", "2 90 0 0 5\n"), r"bad\.bvh:\d+: frame 1 has 14 values"),
        (lambda t: t.replace("2 90 0 0\n", "2 9O 0 0\n"), "not a number"),
        (lambda t: t.split("MOTION")[0] + "MOTION\nFrames: 0\nFrame Time: 0.1\n", "no frames"),
    ],
)
def test_block_parse_errors_still_name_the_line(tmp_path, edit, message):
    path = tmp_path / "bad.bvh"
    path.write_text(edit(arm_bvh()))
    with pytest.raises(BvhError, match=message):
        load_bvh(path)


# --- Up axis and units --------------------------------------------------------------------------------------------

@pytest.fixture
def mixamo_style_path():
    return Path(__file__).resolve().parents[2] / "data" / "motions" / "mixamo_style.bvh"


#: A constant turn of the whole clip taking +Y to each axis: (channel order, angles).
TURNS = {"+y": ("Xrotation", [0.0]), "-y": ("Xrotation", [180.0]), "+z": ("Xrotation", [90.0]),
         "-z": ("Xrotation", [-90.0]), "+x": ("Zrotation", [-90.0]), "-x": ("Zrotation", [90.0])}


def turned(text: str, channel: str, angles_per_frame) -> str:
    """The clip under a new root ``World`` whose one rotation channel takes ``angles_per_frame`` (one per frame, or
    one for all): the whole skeleton, motion included, turned in the file's axes."""
    hierarchy, motion = text.split("MOTION\n", 1)
    hierarchy = hierarchy.replace("ROOT ", "JOINT ", 1).replace("HIERARCHY\n", "", 1)
    header = "HIERARCHY\nROOT World\n{\nOFFSET 0 0 0\nCHANNELS 1 " + channel + "\n"
    lines = motion.splitlines()
    frames = lines[2:]
    angles = np.broadcast_to(np.asarray(angles_per_frame, dtype=float), (len(frames),))
    frames = [f"{angle:.6f} {line}" for angle, line in zip(angles, frames)]
    return header + hierarchy + "}\nMOTION\n" + "\n".join(lines[:2] + frames) + "\n"


def test_mixamo_style_clip_rest_pose_misleads_but_the_motion_does_not(mixamo_style_path):
    motion = load_bvh(mixamo_style_path)
    assert {"Hips", "Spine", "Spine1", "Spine2", "Neck", "Head", "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand",
            "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase"} <= set(motion.joint_names)
    rest = motion.rest_positions()
    spine = rest[motion.joint_index("Head")] - rest[motion.joint_index("Hips")]
    assert abs(spine[0]) > 10 * max(abs(spine[1]), abs(spine[2]))  # the rest pose lies along X
    estimate = detect_up_axis(motion)
    assert estimate.axis == "+y" and not estimate.weak and estimate.agreement == 1.0
    units = detect_units(motion)
    assert units.name == "cm" and not units.weak


@pytest.mark.parametrize("axis", sorted(TURNS))
def test_up_axis_detected_whichever_way_the_clip_is_turned(mixamo_style_path, axis):
    channel, angles = TURNS[axis]
    motion = parse_bvh(turned(mixamo_style_path.read_text(), channel, angles), source="turned.bvh")
    estimate = detect_up_axis(motion)
    assert estimate.axis == axis and not estimate.weak, estimate
    upright = motion.world_positions() @ up_axis_rotation(estimate.axis).T
    head, feet = motion.joint_index("Head"), [motion.joint_index("LeftFoot"), motion.joint_index("RightFoot")]
    assert np.all(upright[:, head, 1] > upright[:, feet, 1].max(axis=1) + 100.0)  # cm


@pytest.mark.parametrize("name, axis", [("zombie", "+z"), ("dab", "+z"), ("jumping", "+z"), ("wave_hello", "+z"),
                                        ("jumping_jacks", "+y")])
def test_up_axis_of_the_shipped_clips(name, axis):
    estimate = detect_up_axis(load_bvh(builtin_motions()[name]))
    assert estimate.axis == axis and not estimate.weak, estimate


def test_weak_evidence_warns_naming_the_file(mixamo_style_path, caplog):
    text = mixamo_style_path.read_text()
    frames = int(text.split("Frames:")[1].split()[0])
    lying = np.where(np.arange(frames) < frames * 0.45, 0.0, 90.0)  # upright, then lying on its back
    motion = parse_bvh(turned(text, "Xrotation", lying), source="rolling.bvh")
    with caplog.at_level("WARNING", logger="amateur_drawings.animate.bvh"):
        estimate = detect_up_axis(motion)
    assert estimate.weak and estimate.agreement < 0.8
    assert "rolling.bvh" in caplog.text and "weak evidence" in caplog.text and "up:" in caplog.text
    caplog.clear()
    with caplog.at_level("WARNING", logger="amateur_drawings.animate.bvh"):
        detect_up_axis(load_bvh(mixamo_style_path))
    assert caplog.text == ""


def test_no_landmarks_falls_back_to_the_rest_pose_with_a_warning(caplog):
    with caplog.at_level("WARNING", logger="amateur_drawings.animate.bvh"):
        estimate = detect_up_axis(parse_bvh(arm_bvh(), source="arm.bvh"))
    assert estimate.weak and estimate.axis == "+x" and "arm.bvh" in caplog.text


@pytest.mark.parametrize("factor, unit", [(1.0, "cm"), (0.01, "m"), (10.0, "mm"), (1 / 2.54, "in")])
def test_units_from_the_skeleton_size(mixamo_style_path, factor, unit):
    motion = load_bvh(mixamo_style_path)
    frames = motion.frames.copy()
    frames[:, :3] *= factor  # the root's position channels
    scaled = dataclasses.replace(motion, offsets=motion.offsets * factor, frames=frames)
    units = detect_units(scaled)
    assert units.name == unit and not units.weak
    # About the same ankle-to-head length in metres whatever the unit (inches are 2.54 cm, not 2.5).
    assert units.foot_to_head * units.metres_per_unit == pytest.approx(1.53, rel=0.03)
    assert detect_up_axis(scaled).axis == "+y"


def test_a_clip_with_no_human_size_is_weak(caplog):
    with caplog.at_level("WARNING", logger="amateur_drawings.animate.bvh"):
        units = detect_units(parse_bvh(arm_bvh(), source="arm.bvh"))
    assert units.weak and "arm.bvh" in caplog.text


def test_up_axis_rotation_spellings():
    np.testing.assert_array_equal(up_axis_rotation("y"), up_axis_rotation("+Y"))
    np.testing.assert_allclose(up_axis_rotation("+z") @ [0, 0, 1], [0, 1, 0])
    np.testing.assert_allclose(up_axis_rotation("-x") @ [-1, 0, 0], [0, 1, 0])
    with pytest.raises(BvhError, match="up axis must be one of"):
        up_axis_rotation("sideways")


# --- Through retargeting: every clip animates upright -------------------------------------------------------------

@pytest.fixture(scope="module")
def rigged_char1(sample_data_dir):
    from amateur_drawings.animate.animation import rig_character
    from amateur_drawings.animate.character import load_character

    return rig_character(load_character(sample_data_dir / "characters" / "char1"), target_vertices=300)


def _upright_fraction(joint_positions, skeleton) -> float:
    """Frames in which the figure stands: the neck above the root, and each foot below its hip, each by at least
    half the drawing's own height for that (screen y points down)."""
    index = skeleton.index
    rest = skeleton.positions
    rises = [(index("root"), index("neck"))]
    rises += [(index(f"{side}_foot"), index(f"{side}_hip")) for side in ("left", "right")]
    upright = np.ones(len(joint_positions), bool)
    for low, high in rises:
        drawn = rest[low, 1] - rest[high, 1]
        upright &= joint_positions[:, low, 1] - joint_positions[:, high, 1] > 0.5 * drawn
    return float(upright.mean())


@pytest.mark.parametrize("name", [*sorted(builtin_motions()), "mixamo_style"])
def test_every_clip_animates_upright(rigged_char1, mixamo_style_path, name):
    from amateur_drawings.animate.animation import animate

    motion = mixamo_style_path if name == "mixamo_style" else builtin_motions()[name]
    clip = animate(rigged_char1, motion, fps=10, max_size_px=160)
    assert _upright_fraction(clip.retargeted[0].joint_positions, rigged_char1.character.skeleton) == 1.0
    # and it moves: the hands travel
    hands = clip.retargeted[0].joint_positions[:, [rigged_char1.character.skeleton.index("left_hand"),
                                                   rigged_char1.character.skeleton.index("right_hand")]]
    assert np.ptp(hands, axis=0).max() > 10


def test_the_rest_pose_axis_would_lay_the_mixamo_clip_down(rigged_char1, mixamo_style_path):
    """What the detection replaces: the rest pose's head-over-root axis (+X in this clip) is not up, nor is any
    axis but +Y; the upright check tells them apart."""
    from amateur_drawings.animate.errors import AnimationError
    from amateur_drawings.animate.retarget import prepare_motion, retarget
    from amateur_drawings.animate.retarget_plan import MotionSettings, plan_for_motion

    motion = load_bvh(mixamo_style_path)
    rest = motion.rest_positions()
    head = rest[motion.joint_index("Head")] - rest[motion.joint_index("Hips")]
    rest_axis = ("+" if head[np.argmax(np.abs(head))] > 0 else "-") + "xyz"[int(np.argmax(np.abs(head)))]
    assert rest_axis == "+x"

    def upright(axis: str) -> float:
        settings = MotionSettings(up=axis)
        prepared = prepare_motion(motion, plan_for_motion(motion, None, settings), settings)
        return _upright_fraction(retarget(prepared, rigged_char1.character.skeleton).joint_positions,
                                 rigged_char1.character.skeleton)

    with pytest.raises(AnimationError, match="no forward direction"):  # lying along the shoulders' axis
        upright(rest_axis)
    assert upright("+y") == 1.0
    for wrong in ("-y", "+z", "-z"):
        assert upright(wrong) < 0.5, wrong


def test_the_package_imports_its_modules_on_first_use():
    import subprocess
    import sys

    code = ("import sys, amateur_drawings.animate as animate, amateur_drawings.animate.bvh; "
            "heavy = [m for m in ('scipy', 'cv2', 'pydantic', 'torch') if m in sys.modules]; "
            "assert not heavy, heavy; "
            "assert sorted(animate.__all__) == sorted(animate._MODULE_OF); "
            "assert all(getattr(animate, name) is not None for name in animate.__all__); "
            "assert animate.parse_bvh.__module__ == 'amateur_drawings.animate.bvh'; "
            "assert 'torch' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)
