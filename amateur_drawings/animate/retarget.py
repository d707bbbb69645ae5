"""Motion retargeting with twisted perspective (paper, Animation).

Per frame the actor's root X and Z are removed and the skeleton is turned about the vertical so that its forward
vector (perpendicular to the average of the shoulder and hip vectors) faces +X. Joint positions are projected onto
the frontal or the sagittal plane, chosen per body-part group by PCA over the whole clip (the plane whose normal has
the larger |cosine| with the third principal component): upper limbs and lower limbs independently, the trunk always
frontal. A group's point cloud is each limb's joints relative to the limb's root (shoulder, hip), so that the plane
follows how the limbs move and point, not where the shoulders sit or how the trunk sways (see :func:`limb_plane`). That mix is the twisted perspective; ``projection="single"`` uses one PCA plane for every bone. Each
character bone takes the global 2D orientation of its motion bone and keeps the drawing's length (no foreshortening);
the root moves by the actor's root offset scaled by the ratio of leg lengths.

Axes after preprocessing: +Y up, +X forward, +Z the actor's right. Frontal view: the actor faces the viewer, screen
x = actor's left (-Z). Sagittal view: screen x = +X when the character moves right (the viewer on the actor's right
side), -X when it moves left. Screen y points down. The BVH-to-character mapping lives in a :class:`RetargetConfig`
(YAML in ``configs/``), or is derived from standard joint names by :func:`auto_config`.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal, Sequence

import numpy as np
import yaml
from pydantic import Field, ValidationError

from amateur_drawings.animate.bvh import BvhMotion
from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.rig import BONE_GROUP, GROUPS, Skeleton
from amateur_drawings.config.base import StrictModel

CONFIG_DIR = Path(__file__).with_name("configs")

Projection = Literal["twisted", "single"]
Facing = Literal["auto", "left", "right"]
Plane = Literal["frontal", "sagittal"]
#: BVH joints of one limb, root first (shoulder, elbow, wrist).
LimbChain = Annotated[tuple[str, ...], Field(min_length=2)]

#: Bones (named by their child joint) that always take the frontal projection: in a side view the shoulder and hip
#: girdles have almost no length to orient.
GIRDLE_BONES = ("right_shoulder", "left_shoulder", "right_hip", "left_hip")
ARM_BONES = ("right_elbow", "right_hand", "left_elbow", "left_hand")
LEG_BONES = ("right_knee", "right_foot", "left_knee", "left_foot")
TRUNK_BONES = ("torso", "neck")


class RetargetConfig(StrictModel):
    """Which BVH joints drive the character, for one BVH skeleton."""

    name: str
    #: The BVH's up axis, e.g. "+y" (CMU, Mixamo) or "+z" (the fair1 clips); None: detected from the rest pose.
    up_axis: Literal["+x", "-x", "+y", "-y", "+z", "-z"] | None = None
    #: The BVH joint whose position is the character's root.
    root: str
    #: Character joint -> [BVH joint at the bone's start, BVH joint at its end]: the character bone ending at that
    #: joint takes the 2D orientation of that BVH segment.
    bones: dict[str, tuple[str, str]]
    #: BVH joints [left, right] of the shoulders and of the hips, for the forward vector.
    shoulders: tuple[str, str]
    hips: tuple[str, str]
    #: BVH joints [left hip, left knee, left ankle, right hip, right knee, right ankle] for the leg-length ratio.
    legs: tuple[str, str, str, str, str, str]
    #: The limbs whose point clouds decide the plane of the arms, and of the legs: one chain per limb, root first
    #: (e.g. [[LeftArm, LeftForeArm, LeftHand], [RightArm, RightForeArm, RightHand]]).
    upper_limbs: tuple[LimbChain, ...] = Field(min_length=1)
    lower_limbs: tuple[LimbChain, ...] = Field(min_length=1)


def load_retarget_config(path: str | os.PathLike) -> RetargetConfig:
    path = Path(path)
    try:
        tree = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as error:
        raise AnimationError(f"{path}: cannot read retarget config: {error}") from None
    try:
        return RetargetConfig.model_validate(tree)
    except ValidationError as error:
        first = error.errors()[0]
        field = ".".join(str(part) for part in first["loc"])
        raise AnimationError(f"{path}: retarget config field {field!r}: {first['msg']}") from None


def builtin_configs() -> dict[str, RetargetConfig]:
    return {path.stem: load_retarget_config(path) for path in sorted(CONFIG_DIR.glob("*.yaml"))}


def config_for_motion(motion: BvhMotion, path: str | os.PathLike | None = None) -> RetargetConfig:
    """The explicit config at ``path``, else the first shipped config whose joints the motion has, else one
    derived from the motion's joint names."""
    if path is not None:
        config = load_retarget_config(path)
        _check_joints(config, motion, str(path))
        return config
    names = set(motion.joint_names)
    for config in builtin_configs().values():
        if _config_joints(config) <= names:
            return config
    return auto_config(motion)


def _config_joints(config: RetargetConfig) -> set[str]:
    joints = {config.root, *config.shoulders, *config.hips, *config.legs}
    for chain in (*config.upper_limbs, *config.lower_limbs):
        joints |= set(chain)
    for start, end in config.bones.values():
        joints |= {start, end}
    return joints


def _check_joints(config: RetargetConfig, motion: BvhMotion, source: str) -> None:
    missing = sorted(_config_joints(config) - set(motion.joint_names))
    if missing:
        raise AnimationError(f"{source}: retarget config {config.name!r} names joints that {motion.source} lacks: "
                             f"{', '.join(missing)}")


# Standard names of each role, compared after lower-casing and removing '_', '-', ' ', '.' (CMU, Mixamo, Rokoko
# and fair1 styles). Sides are matched as prefixes "left"/"l" and suffixes "left"/"l".
_ROLE_NAMES = {
    "upper_arm": ("arm", "upperarm", "shoulder"),
    "lower_arm": ("forearm", "elbow", "lowerarm"),
    "hand": ("hand", "wrist"),
    "upper_leg": ("upleg", "thigh", "upperleg", "hip"),
    "lower_leg": ("leg", "knee", "shin", "lowerleg", "calf"),
    "foot": ("foot", "ankle"),
}
_HIPS_NAMES = ("hips", "pelvis", "hip", "root")
_HEAD_NAMES = ("head",)


def _normalise(name: str) -> str:
    return re.sub(r"[_\-\s.]", "", name.rsplit(":", 1)[-1].lower())


def auto_config(motion: BvhMotion) -> RetargetConfig:
    """A retarget config from standard joint names (CMU ``LeftArm``/``LeftShoulder``, Mixamo ``mixamorig:LeftArm``,
    Rokoko ``LeftThigh``/``LeftShin``, ``l_forearm`` ...). Raises :class:`AnimationError` naming missing roles."""
    lookup: dict[str, str] = {}
    for name in motion.joint_names:
        lookup.setdefault(_normalise(name), name)

    def find(candidates: list[str]) -> str | None:
        return next((lookup[c] for c in candidates if c in lookup), None)

    found: dict[str, str] = {}
    missing: list[str] = []
    hips = find(list(_HIPS_NAMES)) or motion.joint_names[0]
    for side, prefixes in (("left", ("left", "l")), ("right", ("right", "r"))):
        used: set[str] = set()
        for role, parts in _ROLE_NAMES.items():
            # Whole side words before short ones: CMU's ``LeftWrist`` is the wrist, its ``lhand`` the hand's end.
            candidates = [f"{prefix}{part}" for prefix in prefixes for part in parts]
            candidates += [f"{part}{prefix}" for prefix in prefixes for part in parts]
            joint = next((lookup[c] for c in candidates if c in lookup and lookup[c] not in used), None)
            if joint is None:
                missing.append(f"{side} {role.replace('_', ' ')}")
            else:
                used.add(joint)
                found[f"{side}_{role}"] = joint
    head = find(list(_HEAD_NAMES))
    if head is None:
        missing.append("head")
    if missing:
        raise AnimationError(
            f"{motion.source}: cannot map the skeleton automatically: no joint found for {', '.join(missing)} "
            f"(joints: {', '.join(motion.joint_names)}); write a retarget config "
            "(see amateur_drawings/animate/configs/)"
        )
    chest = _common_ancestor(motion, found["left_upper_arm"], found["right_upper_arm"])
    bones = {
        "torso": (hips, chest),
        "neck": (chest, head),
    }
    for side in ("left", "right"):
        bones[f"{side}_shoulder"] = (chest, found[f"{side}_upper_arm"])
        bones[f"{side}_elbow"] = (found[f"{side}_upper_arm"], found[f"{side}_lower_arm"])
        bones[f"{side}_hand"] = (found[f"{side}_lower_arm"], found[f"{side}_hand"])
        bones[f"{side}_hip"] = (hips, found[f"{side}_upper_leg"])
        bones[f"{side}_knee"] = (found[f"{side}_upper_leg"], found[f"{side}_lower_leg"])
        bones[f"{side}_foot"] = (found[f"{side}_lower_leg"], found[f"{side}_foot"])
    arms = tuple(tuple(found[f"{s}_{r}"] for r in ("upper_arm", "lower_arm", "hand")) for s in ("left", "right"))
    legs = tuple(tuple(found[f"{s}_{r}"] for r in ("upper_leg", "lower_leg", "foot")) for s in ("left", "right"))
    return RetargetConfig(
        name=f"auto:{Path(motion.source).stem}", root=hips, bones=bones,
        shoulders=(found["left_upper_arm"], found["right_upper_arm"]),
        hips=(found["left_upper_leg"], found["right_upper_leg"]),
        legs=legs[0] + legs[1], upper_limbs=arms, lower_limbs=legs,
    )


def _common_ancestor(motion: BvhMotion, first: str, second: str) -> str:
    def chain(index: int) -> list[int]:
        out = []
        while index >= 0:
            out.append(index)
            index = int(motion.parents[index])
        return out

    ancestors = set(chain(motion.joint_index(first)))
    for index in chain(motion.joint_index(second)):
        if index in ancestors:
            return motion.joint_names[index]
    return motion.joint_names[0]


def up_axis_rotation(up_axis: str) -> np.ndarray:
    """The rotation taking the BVH's ``up_axis`` (e.g. "+z") to +Y, keeping the frame right-handed."""
    return {
        "+y": np.eye(3),
        "-y": np.diag([1.0, -1.0, -1.0]),
        "+z": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
        "-z": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),
        "+x": np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]),
        "-x": np.array([[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]]),
    }[up_axis]


def detect_up_axis(motion: BvhMotion, config: RetargetConfig) -> str:
    """The axis along which the rest pose's head sits furthest from its root (+Z for the fair1 clips)."""
    rest = motion.rest_positions()
    head = rest[motion.joint_index(config.bones["neck"][1])] - rest[motion.joint_index(config.root)]
    axis = int(np.argmax(np.abs(head)))
    return ("+" if head[axis] >= 0 else "-") + "xyz"[axis]


@dataclass(frozen=True, eq=False)
class PreparedMotion:
    """A clip in the retargeting frame: ``positions`` ``(F, J, 3)`` +Y up, root above the origin, facing +X."""

    positions: np.ndarray
    #: ``(F,)`` root height above its first-frame height, and ``(F,)`` distance travelled forward.
    root_rise: np.ndarray
    root_forward: np.ndarray
    leg_length: float
    frame_time_s: float
    config: RetargetConfig
    motion: BvhMotion

    def joints(self, names) -> np.ndarray:
        return np.asarray([self.motion.joint_index(name) for name in names], dtype=np.int64)


def prepare_motion(motion: BvhMotion, config: RetargetConfig) -> PreparedMotion:
    """Forward kinematics, then the paper's preprocessing (root X/Z removed, forward vector along +X)."""
    _check_joints(config, motion, config.name)
    positions = motion.world_positions() @ up_axis_rotation(config.up_axis or detect_up_axis(motion, config)).T
    root = positions[:, motion.joint_index(config.root)].copy()
    positions = positions - np.stack([root[:, 0], np.zeros(len(root)), root[:, 2]], axis=1)[:, None]
    index = motion.joint_index
    across = (positions[:, index(config.shoulders[0])] - positions[:, index(config.shoulders[1])]
              + positions[:, index(config.hips[0])] - positions[:, index(config.hips[1])]) / 2.0
    # Forward = across (pointing to the actor's left) x up = (-across_z, 0, across_x).
    forward = np.stack([-across[:, 2], np.zeros(len(across)), across[:, 0]], axis=1)
    length = np.linalg.norm(forward, axis=1)
    if np.any(length < 1e-9):
        raise AnimationError(f"{motion.source}: shoulders and hips coincide in a frame; no forward direction")
    forward /= length[:, None]
    cos, sin = forward[:, 0], forward[:, 2]
    x, z = positions[..., 0], positions[..., 2]
    positions = np.stack([cos[:, None] * x + sin[:, None] * z, positions[..., 1],
                          -sin[:, None] * x + cos[:, None] * z], axis=-1)
    # Root motion: forward travel (horizontal root velocity along each frame's forward vector) and rise.
    step = np.diff(root, axis=0, prepend=root[:1])
    root_forward = np.cumsum(step[:, 0] * forward[:, 0] + step[:, 2] * forward[:, 2])
    legs = [index(name) for name in config.legs]
    first = positions[0]
    leg_length = float(np.mean([np.linalg.norm(first[legs[1 + 3 * s]] - first[legs[3 * s]])
                                + np.linalg.norm(first[legs[2 + 3 * s]] - first[legs[1 + 3 * s]]) for s in (0, 1)]))
    return PreparedMotion(positions=positions, root_rise=root[:, 1] - root[0, 1], root_forward=root_forward,
                          leg_length=leg_length, frame_time_s=motion.frame_time_s, config=config, motion=motion)


def choose_plane(clouds: Sequence[np.ndarray]) -> Plane:
    """PCA of point clouds ``(..., 3)``: frontal (normal +X) or sagittal (normal +Z), whichever normal is closer to
    the third principal component (paper, Animation). Each cloud is centred on its own mean and their scatter
    matrices summed, so the offset between clouds (left and right limb) is not taken for motion."""
    scatter = np.zeros((3, 3))
    for cloud in clouds:
        centered = cloud.reshape(-1, 3) - cloud.reshape(-1, 3).mean(axis=0)
        scatter += centered.T @ centered
    _, vectors = np.linalg.eigh(scatter)
    third = vectors[:, 0]  # eigh: ascending eigenvalues
    return "frontal" if abs(third[0]) >= abs(third[2]) else "sagittal"


def limb_plane(prepared: PreparedMotion, limbs: Sequence[Sequence[str]]) -> Plane:
    """The plane of a limb group: PCA over each limb's joints relative to its root joint, every frame.

    Relative to the shoulder, an arm's cloud spans the directions the arm points and swings in; absolute positions
    of both arms would also span the shoulder width, so arms reaching forward (zombie: forward and lateral spread,
    vertical least) picked the frontal plane and foreshortened to short, unstable 2D bones."""
    clouds = []
    for chain in limbs:
        joints = prepared.positions[:, prepared.joints(chain)]
        clouds.append(joints[:, 1:] - joints[:, :1])  # the root itself is always at the origin
    return choose_plane(clouds)


def choose_planes(prepared: PreparedMotion, projection: Projection = "twisted") -> dict[str, Plane]:
    """The plane of each bone class: ``{"trunk", "arms", "legs", "girdle"}``."""
    config = prepared.config
    if projection == "single":
        every = sorted(_config_joints(config))
        plane = choose_plane([prepared.positions[:, prepared.joints(every)]])
        return {"trunk": plane, "arms": plane, "legs": plane, "girdle": "frontal"}
    if projection != "twisted":
        raise AnimationError(f"projection must be 'twisted' or 'single', got {projection!r}")
    return {
        "trunk": "frontal",
        "arms": limb_plane(prepared, config.upper_limbs),
        "legs": limb_plane(prepared, config.lower_limbs),
        "girdle": "frontal",
    }


def bone_class(joint: str) -> str:
    if joint in GIRDLE_BONES:
        return "girdle"
    if joint in ARM_BONES:
        return "arms"
    if joint in LEG_BONES:
        return "legs"
    return "trunk"


def project(points: np.ndarray, plane: Plane, facing_sign: float) -> np.ndarray:
    """``(..., 3)`` -> ``(..., 2)`` screen coordinates (y down) on the given plane."""
    if plane == "frontal":
        return np.stack([-points[..., 2], -points[..., 1]], axis=-1)
    return np.stack([facing_sign * points[..., 0], -points[..., 1]], axis=-1)


def view_depth(points: np.ndarray, plane: Plane, facing_sign: float) -> np.ndarray:
    """Distance towards the viewer of that plane's view (larger = nearer, drawn later)."""
    return points[..., 0] if plane == "frontal" else facing_sign * points[..., 2]


def facing_of(skeleton: Skeleton) -> Literal["left", "right"]:
    """Which way a drawing faces: a head well to one side of the chest is a profile facing that way; frontal
    drawings move right, as in the paper."""
    shoulders = abs(skeleton.position("left_shoulder")[0] - skeleton.position("right_shoulder")[0])
    offset = skeleton.position("neck")[0] - skeleton.position("torso")[0]
    scale = max(shoulders, 0.25 * float(np.linalg.norm(skeleton.position("neck") - skeleton.position("torso"))), 1e-6)
    return "left" if offset < -0.5 * scale else "right"


@dataclass(frozen=True, eq=False)
class Retargeted:
    """The character's joint positions per frame and the groups' draw order."""

    #: ``(F, J, 2)`` in texture pixels, joints in the skeleton's order.
    joint_positions: np.ndarray
    #: ``(F, 9)`` group indices (into ``GROUPS``), back to front.
    draw_order: np.ndarray
    frame_time_s: float
    planes: dict[str, Plane]
    facing: Literal["left", "right"]


def retarget(
    prepared: PreparedMotion,
    skeleton: Skeleton,
    projection: Projection = "twisted",
    facing: Facing = "auto",
    frame_indices: np.ndarray | None = None,
) -> Retargeted:
    """Pose ``skeleton`` by ``prepared`` for ``frame_indices`` (default: every frame)."""
    config = prepared.config
    planes = choose_planes(prepared, projection)
    direction = facing_of(skeleton) if facing == "auto" else facing
    if direction not in ("left", "right"):
        raise AnimationError(f"facing must be 'auto', 'left' or 'right', got {facing!r}")
    sign = 1.0 if direction == "right" else -1.0
    frames = np.arange(prepared.positions.shape[0]) if frame_indices is None else np.asarray(frame_indices)
    positions3d = prepared.positions[frames]
    num_frames = len(frames)

    rest = skeleton.positions
    out = np.zeros((num_frames, len(skeleton.names), 2))
    scale = skeleton.leg_length_px() / max(prepared.leg_length, 1e-9)
    root_index = skeleton.index("root")
    out[:, root_index] = rest[root_index] + np.stack(
        [sign * prepared.root_forward[frames], -prepared.root_rise[frames]], axis=1) * scale
    for child, name in enumerate(skeleton.names):
        parent = int(skeleton.parents[child])
        if parent < 0:
            continue
        rest_vector = rest[child] - rest[parent]
        length = float(np.linalg.norm(rest_vector))
        if name not in config.bones or length < 1e-9:
            out[:, child] = out[:, parent] + rest_vector  # e.g. ``hip``, the root's zero-length twin
            continue
        start, end = (prepared.motion.joint_index(joint) for joint in config.bones[name])
        plane = planes[bone_class(name)]
        segment3d = positions3d[:, end] - positions3d[:, start]
        segment = project(segment3d, plane, sign)
        segment_length = np.linalg.norm(segment, axis=1)
        # A bone pointing at the viewer has no 2D orientation; it keeps the drawing's.
        degenerate = segment_length < 1e-3 * np.maximum(np.linalg.norm(segment3d, axis=1), 1e-9)
        unit = np.where(degenerate[:, None], rest_vector / length, segment / np.maximum(segment_length, 1e-12)[:, None])
        out[:, child] = out[:, parent] + length * unit

    draw_order = _draw_order(prepared, positions3d, planes, sign)
    return Retargeted(joint_positions=out, draw_order=draw_order,
                      frame_time_s=prepared.frame_time_s, planes=planes, facing=direction)


def _draw_order(prepared: PreparedMotion, positions3d: np.ndarray, planes: dict[str, Plane], sign: float) -> np.ndarray:
    """Back-to-front group order per frame from each limb segment's depth in its own view; the trunk sits at 0
    (the root is above the origin), and on ties limbs are drawn over it."""
    config = prepared.config
    depth = np.zeros((positions3d.shape[0], len(GROUPS)))
    for joint, group in BONE_GROUP.items():
        if group == "trunk" or joint not in config.bones:
            continue
        start, end = (prepared.motion.joint_index(name) for name in config.bones[joint])
        middle = (positions3d[:, start] + positions3d[:, end]) / 2.0
        depth[:, GROUPS.index(group)] = view_depth(middle, planes[bone_class(joint)], sign)
    return np.argsort(depth, axis=1, kind="stable")


def resample_indices(num_frames: int, frame_time_s: float, fps: float, max_frames: int | None = None) -> np.ndarray:
    """Source frame per output frame at ``fps`` (nearest in time), so playback speed is the capture's."""
    if fps <= 0:
        raise AnimationError(f"fps must be positive, got {fps}")
    duration = num_frames * frame_time_s
    count = max(1, int(np.floor(duration * fps + 1e-9)))
    if max_frames is not None:
        count = min(count, int(max_frames))
    times = np.arange(count) / fps
    return np.clip(np.round(times / frame_time_s).astype(np.int64), 0, num_frames - 1)
