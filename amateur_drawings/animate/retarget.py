"""Motion retargeting with twisted perspective (paper, Animation), for any character skeleton.

What drives what is a :class:`RetargetPlan`: the AnimatedDrawings reference's retarget config (character bone ->
two BVH joints, BVH joints grouped by projection plane, character bones grouped into draw passes ordered by the
depth of BVH "depth driver" joints, the chains that scale the root motion). The reference's files become plans
through :func:`plan_from_reference`; our own shorter format (:class:`RetargetConfig`, YAML in ``configs/``, or
derived from standard joint names by :func:`auto_config`) through :func:`plan_from_config`.

Per frame the actor's root is moved to the origin and the skeleton turned about the vertical so that its forward
vector (perpendicular to the mean of the ``forward_pairs`` directions) faces +X. Joint positions are projected onto
the frontal or the sagittal plane of their group: fixed, chosen by the reference's PCA (``pca``), or by our PCA of
each limb relative to its first joint (``limb_pca``, see :func:`limb_plane`). That mix is the twisted perspective;
``projection="single"`` uses one PCA plane for every group that is not ``fixed``. Each mapped character bone takes
the global 2D orientation of its BVH segment and keeps the drawing's length (no foreshortening).

Axes after preprocessing: +Y up, +X forward, +Z the actor's right. Frontal view: the actor faces the viewer, screen
x = actor's left (-Z). Sagittal view: screen x = +X when the character moves right (the viewer on the actor's right
side), -X when it moves left. Screen y points down.
"""

from __future__ import annotations

import logging
import os
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Literal, Sequence

import numpy as np
from pydantic import Field, ValidationError

from amateur_drawings.animate.bvh import BvhMotion, detect_up_axis, up_axis_rotation
from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.reference_configs import (
    CharBodypartGroup, is_reference_retarget, load_reference_retarget, reference_example,
)
from amateur_drawings.animate.rig import Skeleton
from amateur_drawings.config.base import StrictModel
from amateur_drawings.config.loader import read_yaml_file
from amateur_drawings.errors import ConfigError
from amateur_drawings.safety.limits import MAX_OUTPUT_FRAMES, LimitError, check_fps, checked_int

logger = logging.getLogger(__name__)

CONFIG_DIR = Path(__file__).with_name("configs")

Projection = Literal["twisted", "single"]
Facing = Literal["auto", "left", "right"]
#: How BVH orientations pose the rig and move its root (see :func:`retarget`): "reference", AnimatedDrawings' rules
#: step for step; "drawn", this project's (shared limbs keep the drawing's fan, a mapped bone takes exactly its BVH
#: orientation, lateral root motion along the actor's own lateral axis, profile drawings move the way they face).
RigRules = Literal["reference", "drawn"]
RIG_RULES = ("reference", "drawn")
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
    #: The BVH's up axis, e.g. "+y" (CMU, Mixamo) or "+z" (the fair1 clips); None: detected over the clip.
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
    #: For characters other than the 16-joint human (six arms, four legs ...), as in the reference's files: the draw
    #: passes (default: trunk, each arm, each leg), which plane class each character bone takes ("trunk", "arms",
    #: "legs", "girdle"; default by the human names, others "trunk") and the character's chains that scale the root
    #: motion against ``legs`` (default: the human legs, foot first).
    char_bodypart_groups: tuple[CharBodypartGroup, ...] | None = None
    bone_planes: dict[str, Literal["trunk", "arms", "legs", "girdle"]] | None = None
    char_root_chains: tuple[Annotated[tuple[str, ...], Field(min_length=2)], ...] | None = None
    #: How the orientations pose the rig (:data:`RigRules`); our format's default is "drawn", the reference's files
    #: always get "reference" (both overridden by ``animate --rig-rules``).
    rig_rules: RigRules = "drawn"


def load_retarget_config(path: str | os.PathLike) -> RetargetConfig:
    path = Path(path)
    try:
        tree = read_yaml_file(path)
    except ConfigError as error:
        raise AnimationError(f"cannot read retarget config: {error}") from None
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


def plan_for_motion(
    motion: BvhMotion,
    retarget: str | os.PathLike | RetargetConfig | RetargetPlan | None = None,
    settings: MotionSettings | None = None,
) -> RetargetPlan:
    """The plan for ``motion``: ``retarget`` as given (a plan, our config, or a YAML file in either format: the
    reference's is recognised by its ``char_joint_bvh_joints_mapping``), else the shipped config whose joints the
    motion has, else one derived from its joint names. A reference config without a motion config's
    ``forward_perp_joint_vectors`` takes the shoulder and hip pairs of the motion's own config."""
    if isinstance(retarget, (str, os.PathLike)):
        retarget = reference_example(str(retarget)) or retarget
    if isinstance(retarget, RetargetPlan):
        plan = retarget
    elif isinstance(retarget, RetargetConfig):
        plan = plan_from_config(retarget)
    elif retarget is not None and is_reference_retarget(retarget):
        plan = plan_from_reference(load_reference_retarget(retarget), str(retarget))
    else:
        plan = plan_from_config(config_for_motion(motion, retarget))
        if retarget is not None:
            plan = replace(plan, source=str(retarget))
    if settings is not None and settings.forward_pairs:
        plan = replace(plan, forward_pairs=settings.forward_pairs)
    if not plan.forward_pairs:
        own = config_for_motion(motion)
        plan = replace(plan, forward_pairs=(tuple(own.shoulders), tuple(own.hips)))
    _check_plan_joints(plan, motion)
    return plan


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


# --- The general retargeting plan ------------------------------------------------------------------------------


@dataclass(frozen=True)
class PlanGroup:
    """BVH joints projected onto one plane. ``method``: "frontal", "sagittal", "pca" (the reference's: PCA of the
    group's joints, root-relative, over the clip) or "limb_pca" (ours: PCA of each limb relative to its first joint,
    see :func:`limb_plane`); ``limbs`` are the chains for "limb_pca" (derived from the joint list when empty).
    ``fixed`` groups keep their plane under ``projection="single"``."""

    name: str
    method: str
    joints: tuple[str, ...]
    limbs: tuple[tuple[str, ...], ...] = ()
    fixed: bool = False


@dataclass(frozen=True)
class DrawGroup:
    """Character bones (named by their distal joint) drawn in one pass, ordered by the mean depth of ``drivers``."""

    char_joints: tuple[str, ...]
    drivers: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class RetargetPlan:
    """What drives what, for any character skeleton and BVH skeleton: the reference's retarget config, which our own
    format (:class:`RetargetConfig`) and :func:`auto_config` translate into (:func:`plan_from_config`)."""

    name: str
    #: Character joint -> (BVH joint, BVH joint): the bone ending at that joint takes that segment's 2D orientation.
    bones: dict[str, tuple[str, str]]
    groups: tuple[PlanGroup, ...]
    draw_groups: tuple[DrawGroup, ...]
    #: Chains of joints whose summed lengths give the character/BVH scale of the root motion.
    root_bvh_chains: tuple[tuple[str, ...], ...]
    root_char_chains: tuple[tuple[str, ...], ...]
    #: The group whose plane the root motion is projected onto.
    root_group: str
    #: BVH joint pairs whose mean direction's perpendicular (about up) is the actor's forward vector.
    forward_pairs: tuple[tuple[str, str], ...]
    #: ("above", target, joint1, joint2): unmap ``target`` when the drawing has it below the joint1->joint2 line.
    runtime_checks: tuple[tuple[str, str, str, str], ...] = ()
    #: Per character bone, the group whose plane it takes; default: the group of its distal BVH joint.
    bone_groups: dict[str, str] = field(default_factory=dict)
    start_location: tuple[float, float, float] = (0.0, 0.0, 0.0)
    up: str | None = None
    #: BVH joint whose path is the root motion; None: the BVH's root.
    root_joint: str | None = None
    source: str = "<plan>"
    #: The rules :func:`retarget` poses the rig by when it is not told (:data:`RigRules`): the format's own.
    rig_rules: RigRules = "drawn"

    def bvh_joints(self) -> set[str]:
        joints = {name for pair in self.bones.values() for name in pair}
        for group in self.groups:
            joints |= set(group.joints) | {name for limb in group.limbs for name in limb}
        for draw in self.draw_groups:
            joints |= set(draw.drivers)
        joints |= {name for chain in self.root_bvh_chains for name in chain}
        joints |= {name for pair in self.forward_pairs for name in pair}
        return joints | ({self.root_joint} if self.root_joint else set())

    def char_joints(self) -> set[str]:
        joints = set(self.bones) | set(self.bone_groups)
        for draw in self.draw_groups:
            joints |= set(draw.char_joints)
        for chain in self.root_char_chains:
            joints |= set(chain)
        for check in self.runtime_checks:
            joints |= set(check[1:])
        return joints

    def plane_group_of_bone(self, joint: str) -> str:
        """The projection group whose plane the character bone ending at ``joint`` takes."""
        if joint in self.bone_groups:
            return self.bone_groups[joint]
        return self.plane_group_of_joint(self.bones[joint][1], f"char_joint_bvh_joints_mapping.{joint}")

    def plane_group_of_joint(self, bvh_joint: str, key: str) -> str:
        """The projection group of a BVH joint: the last group naming it, as in the reference."""
        owner = None
        for group in self.groups:
            if bvh_joint in group.joints:
                owner = group.name
        if owner is None:
            raise AnimationError(f"{self.source}: {key}: BVH joint {bvh_joint!r} is in no "
                                 "bvh_projection_bodypart_groups entry, so it has no projection plane")
        return owner


def plan_from_config(config: RetargetConfig) -> RetargetPlan:
    """Our own format as a plan: trunk and girdle frontal, arms and legs by limb PCA, the reference's draw groups
    (trunk driven by the root, each arm by its hand, each leg by its foot), root motion on the legs' plane."""
    bones = dict(config.bones)
    groups = (
        PlanGroup("trunk", "frontal", tuple(dict.fromkeys([config.root] + [j for n in TRUNK_BONES if n in bones
                                                                         for j in bones[n]]))),
        PlanGroup("arms", "limb_pca", tuple(j for chain in config.upper_limbs for j in chain), config.upper_limbs),
        PlanGroup("legs", "limb_pca", tuple(j for chain in config.lower_limbs for j in chain), config.lower_limbs),
        PlanGroup("girdle", "frontal", (), fixed=True),
    )
    bone_groups = {name: (config.bone_planes or {}).get(name, bone_class(name)) for name in bones}
    if config.char_bodypart_groups is not None:
        draw_groups = [DrawGroup(tuple(g.char_joints), tuple(g.bvh_depth_drivers)) for g in config.char_bodypart_groups]
    else:
        draw_groups = [DrawGroup(("right_shoulder", "left_shoulder", "right_hip", "left_hip", "hip", "torso", "neck"),
                                 (config.root,))]
        for side in ("left", "right"):
            if f"{side}_hand" in bones:
                draw_groups.append(DrawGroup((f"{side}_elbow", f"{side}_hand"), (bones[f"{side}_hand"][1],)))
        for side in ("left", "right"):
            if f"{side}_foot" in bones:
                draw_groups.append(DrawGroup((f"{side}_knee", f"{side}_foot"), (bones[f"{side}_foot"][1],)))
    legs = config.legs
    char_chains = config.char_root_chains or (("left_foot", "left_knee", "left_hip"),
                                              ("right_foot", "right_knee", "right_hip"))
    return RetargetPlan(
        name=config.name, bones=bones, groups=groups, draw_groups=tuple(draw_groups),
        root_bvh_chains=((legs[2], legs[1], legs[0]), (legs[5], legs[4], legs[3])),
        root_char_chains=tuple(tuple(chain) for chain in char_chains),
        root_group="legs", forward_pairs=(tuple(config.shoulders), tuple(config.hips)),  # type: ignore[arg-type]
        bone_groups=bone_groups, up=config.up_axis, root_joint=config.root, source=config.name,
        rig_rules=config.rig_rules,
    )


def plan_from_reference(config, source: str, forward_pairs=()) -> RetargetPlan:
    """A reference retarget config (:class:`~amateur_drawings.animate.reference_configs.ReferenceRetargetConfig`) as a
    plan; ``forward_pairs`` come from the motion config (``forward_perp_joint_vectors``)."""
    groups = tuple(PlanGroup(group.name, "sagittal" if group.method == "saggital" else group.method,
                             tuple(group.bvh_joint_names)) for group in config.bvh_projection_bodypart_groups)
    return RetargetPlan(
        name=Path(source).stem, bones={k: (v[0], v[1]) for k, v in config.char_joint_bvh_joints_mapping.items()},
        groups=groups,
        draw_groups=tuple(DrawGroup(tuple(g.char_joints), tuple(g.bvh_depth_drivers))
                          for g in config.char_bodypart_groups),
        root_bvh_chains=tuple(tuple(c) for c in config.char_bvh_root_offset.bvh_joints),
        root_char_chains=tuple(tuple(c) for c in config.char_bvh_root_offset.char_joints),
        root_group=config.char_bvh_root_offset.bvh_projection_bodypart_group_for_offset,
        forward_pairs=tuple((a, b) for a, b in forward_pairs),
        runtime_checks=tuple(tuple(check) for check in config.char_runtime_checks),  # type: ignore[misc]
        start_location=tuple(float(v) for v in config.char_starting_location),  # type: ignore[arg-type]
        source=source, rig_rules="reference",
    )


@dataclass(frozen=True)
class MotionSettings:
    """A motion config's settings (:class:`~amateur_drawings.animate.reference_configs.MotionConfig`): frames
    ``[start, end)`` (None: to the end), frame time and up axis overrides, scale, forward pairs, ground joint."""

    start_frame: int = 0
    end_frame: int | None = None
    frame_time_s: float | None = None
    scale: float = 1.0
    up: str | None = None
    forward_pairs: tuple[tuple[str, str], ...] = ()
    groundplane_joint: str | None = None
    source: str = "<motion>"

    @classmethod
    def from_config(cls, config, source: str) -> "MotionSettings":
        return cls(start_frame=config.start_frame_idx, end_frame=config.end_frame_idx or None,
                   frame_time_s=config.frame_time, scale=config.scale, up=config.up,
                   forward_pairs=tuple((a, b) for a, b in config.forward_perp_joint_vectors),
                   groundplane_joint=config.groundplane_joint, source=source)


def slice_motion(motion: BvhMotion, settings: MotionSettings) -> BvhMotion:
    """The clip's frames ``[start_frame, end_frame)`` as the reference slices them (an end past the clip is clamped
    with a warning), with the frame time override; :class:`AnimationError` naming the motion config otherwise."""
    start, end = settings.start_frame, settings.end_frame or motion.num_frames
    if end > motion.num_frames:
        logger.warning("%s: end_frame_idx %d is past the clip's %d frames (%s); using %d", settings.source, end,
                       motion.num_frames, motion.source, motion.num_frames)
        end = motion.num_frames
    if start >= end:
        raise AnimationError(f"{settings.source}: start_frame_idx {start} must be below end_frame_idx {end} "
                             f"({motion.source} has {motion.num_frames} frames)")
    if (start, end) == (0, motion.num_frames) and settings.frame_time_s is None:
        return motion
    return replace(motion, frames=motion.frames[start:end], frame_time_s=settings.frame_time_s or motion.frame_time_s)


@dataclass(frozen=True, eq=False)
class PreparedMotion:
    """A clip in the retargeting frame: ``positions`` ``(F, J, 3)`` +Y up, the root at the origin, facing +X."""

    positions: np.ndarray
    #: ``(F, 3)`` the root's path in the same frame (each frame's delta turned by that frame's facing), summed.
    root_path: np.ndarray
    #: Sum of the root-offset chains' lengths (first frame).
    chain_length: float
    frame_time_s: float
    config: RetargetPlan
    motion: BvhMotion
    up: str
    #: ``(F,)`` the root's lateral path as the reference sums it for a frontal root plane: each step projected on
    #: ``(-f_z, 0, -f_x)`` for that frame's forward vector ``f``, in the clip turned once so that its first frame
    #: faces +X (lateral only while the actor keeps facing that way; see :func:`retarget`'s ``rig_rules``).
    reference_lateral: np.ndarray | None = None

    def joints(self, names) -> np.ndarray:
        return np.asarray([self.motion.joint_index(name) for name in names], dtype=np.int64)

    @property
    def root_rise(self) -> np.ndarray:
        return self.root_path[:, 1]

    @property
    def root_forward(self) -> np.ndarray:
        return self.root_path[:, 0]


def as_plan(config: RetargetConfig | RetargetPlan) -> RetargetPlan:
    return config if isinstance(config, RetargetPlan) else plan_from_config(config)


def _check_plan_joints(plan: RetargetPlan, motion: BvhMotion) -> None:
    missing = sorted(plan.bvh_joints() - set(motion.joint_names))
    if missing:
        raise AnimationError(f"{plan.source}: retarget config {plan.name!r} names BVH joints that {motion.source} "
                             f"lacks: {', '.join(missing)}")


def prepare_motion(motion: BvhMotion, config: RetargetConfig | RetargetPlan,
                   settings: MotionSettings | None = None) -> PreparedMotion:
    """Frame range, forward kinematics, up axis to +Y, then the paper's preprocessing: every frame's root moved to
    the origin and the actor turned about the vertical so its forward vector faces +X."""
    plan = as_plan(config)
    settings = settings or MotionSettings()
    names = set(motion.joint_names)
    for key, joints in (("forward_perp_joint_vectors", [j for pair in settings.forward_pairs for j in pair]),
                        ("groundplane_joint", [settings.groundplane_joint] if settings.groundplane_joint else [])):
        missing = sorted(set(joints) - names)  # the reference requires them to exist too
        if missing:
            raise AnimationError(f"{settings.source}: {key}: {motion.source} has no joint {', '.join(missing)} "
                                 f"(joints: {', '.join(motion.joint_names)})")
    if settings.forward_pairs:
        plan = replace(plan, forward_pairs=settings.forward_pairs)
    if not plan.forward_pairs:
        raise AnimationError(f"{plan.source}: no forward_perp_joint_vectors: give a motion config with them")
    _check_plan_joints(plan, motion)
    motion = slice_motion(motion, settings)
    world = motion.world_positions() * settings.scale
    # An explicit axis (motion config, our config's up_axis) wins; else gravity over the clip, warning when weak.
    up = settings.up or plan.up or detect_up_axis(motion, positions=world).axis
    positions = world @ up_axis_rotation(up).T
    root = positions[:, motion.joint_index(plan.root_joint) if plan.root_joint else 0].copy()
    positions = positions - root[:, None]
    index = motion.joint_index
    across = np.zeros((len(positions), 3))
    for first, second in plan.forward_pairs:
        vector = positions[:, index(second)] - positions[:, index(first)]
        across += vector / np.maximum(np.linalg.norm(vector, axis=1, keepdims=True), 1e-5)
    # Forward = up x (mean first->second direction, e.g. left->right shoulder) = (a_z, 0, -a_x).
    forward = np.stack([across[:, 2], np.zeros(len(across)), -across[:, 0]], axis=1)
    length = np.linalg.norm(forward, axis=1)
    if np.any(length < 1e-9):
        raise AnimationError(f"{motion.source}: the forward_perp_joint_vectors joints line up vertically in a frame; "
                             "no forward direction")
    forward /= length[:, None]
    def turn(points: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:  # about +Y, per frame
        c, s = (cos, sin) if points.ndim == 2 else (cos[:, None], sin[:, None])
        x, z = points[..., 0], points[..., 2]
        return np.stack([c * x + s * z, points[..., 1], -s * x + c * z], axis=-1)

    facing = (forward[:, 0], forward[:, 2])  # turns each frame's forward to +X
    positions = turn(positions, *facing)
    step = np.diff(root, axis=0, prepend=root[:1])
    root_path = np.cumsum(turn(step, *facing), axis=0)
    # The reference turns the clip once, by its first frame's forward vector, and takes each frame's forward there.
    once = (np.full(len(forward), forward[0, 0]), np.full(len(forward), forward[0, 2]))
    forward_once, step_once = turn(forward, *once), turn(step, *once)
    reference_lateral = np.cumsum(-forward_once[:, 2] * step_once[:, 0] - forward_once[:, 0] * step_once[:, 2])
    first = positions[0]
    chain_length = float(sum(np.linalg.norm(first[index(b)] - first[index(a)])
                             for chain in plan.root_bvh_chains for a, b in zip(chain, chain[1:])))
    return PreparedMotion(positions=positions, root_path=root_path, chain_length=chain_length,
                          frame_time_s=motion.frame_time_s, config=plan, motion=motion, up=up,
                          reference_lateral=reference_lateral)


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


def reference_pca_plane(points: np.ndarray) -> Plane:
    """The reference's ``pca`` method: one cloud of every joint of the group in every frame (root-relative, facing
    +X), its third principal component against +X (frontal) and +Z (sagittal); frontal only when strictly closer."""
    third = _third_component(points.reshape(-1, 3))
    return "frontal" if abs(third[0]) > abs(third[2]) else "sagittal"


def _third_component(cloud: np.ndarray) -> np.ndarray:
    centered = cloud - cloud.mean(axis=0)
    _, vectors = np.linalg.eigh(centered.T @ centered)
    return vectors[:, 0]


def limb_chains(motion: BvhMotion, joints: Sequence[str]) -> list[list[str]]:
    """Split a group's joint list into limbs: a new limb starts wherever a joint is not the previous one's child."""
    chains: list[list[str]] = []
    for name in joints:
        if chains and int(motion.parents[motion.joint_index(name)]) == motion.joint_index(chains[-1][-1]):
            chains[-1].append(name)
        else:
            chains.append([name])
    return [chain for chain in chains if len(chain) >= 2]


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
    """The plane of each projection group, by name."""
    plan = prepared.config
    if projection not in ("twisted", "single"):
        raise AnimationError(f"projection must be 'twisted' or 'single', got {projection!r}")
    planes: dict[str, Plane] = {}
    for group in plan.groups:
        if group.method in ("frontal", "sagittal"):
            planes[group.name] = group.method  # type: ignore[assignment]
        elif group.method == "pca":
            planes[group.name] = reference_pca_plane(prepared.positions[:, prepared.joints(group.joints)])
        elif group.method == "limb_pca":
            limbs = group.limbs or limb_chains(prepared.motion, group.joints)
            planes[group.name] = limb_plane(prepared, limbs) if limbs else "frontal"
        else:
            raise AnimationError(f"{plan.source}: group {group.name!r}: unknown method {group.method!r}")
    if projection == "single":
        every = sorted({j for group in plan.groups if not group.fixed for j in group.joints})
        plane = choose_plane([prepared.positions[:, prepared.joints(every)]])
        planes.update({group.name: plane for group in plan.groups if not group.fixed})
    return planes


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
    drawings, and skeletons without the human neck, torso and shoulders, move right, as in the paper."""
    if not {"left_shoulder", "right_shoulder", "neck", "torso"} <= set(skeleton.names):
        return "right"
    shoulders = abs(skeleton.position("left_shoulder")[0] - skeleton.position("right_shoulder")[0])
    offset = skeleton.position("neck")[0] - skeleton.position("torso")[0]
    scale = max(shoulders, 0.25 * float(np.linalg.norm(skeleton.position("neck") - skeleton.position("torso"))), 1e-6)
    return "left" if offset < -0.5 * scale else "right"


@dataclass(frozen=True, eq=False)
class Retargeted:
    """The character's joint positions per frame and its bones' draw order."""

    #: ``(F, J, 2)`` in texture pixels, joints in the skeleton's order.
    joint_positions: np.ndarray
    #: ``(F, K)`` per frame, skeleton joint indices (each naming the bone ending there), back to front; the mesh's
    #: triangle groups are these indices (see :func:`amateur_drawings.animate.animation.bone_groups`).
    draw_order: np.ndarray
    frame_time_s: float
    planes: dict[str, Plane]
    facing: Literal["left", "right"]
    #: ``(F, 2)`` the root's offset from its drawn position, in texture pixels (screen y down).
    root_offset: np.ndarray | None = None
    #: Character joints the runtime checks unmapped (e.g. a tadpole figure's neck).
    unmapped: tuple[str, ...] = ()
    #: The rules the rig was posed by (:data:`RigRules`), and the retarget config that drove it.
    rig_rules: str = "drawn"
    retarget: str = ""


def check_character(plan: RetargetPlan, skeleton: Skeleton, motion: BvhMotion | None = None,
                    settings: MotionSettings | None = None) -> None:
    """:class:`AnimationError` naming the retarget config and the joints the character lacks; given the ``motion``,
    it also names the shipped retarget configs that fit this skeleton and clip (:func:`fitting_plans`)."""
    missing = sorted(plan.char_joints() - set(skeleton.names))
    if missing:
        hint = ""
        if motion is not None:
            fitting = [str(path) for path, _ in fitting_plans(motion, skeleton, settings)]
            hint = (f"; retarget configs that fit this skeleton and {Path(motion.source).name}: "
                    f"{', '.join(fitting)} (--retarget FILE)" if fitting else
                    "; no shipped retarget config fits it: write one (see amateur_drawings/animate/configs/ and "
                    "amateur_drawings/sample_data/reference_configs/retarget/)")
        raise AnimationError(f"{plan.source}: names character joints the skeleton lacks: {', '.join(missing)} "
                             f"(skeleton: {', '.join(skeleton.names)}){hint}")


def fitting_plans(motion: BvhMotion, skeleton: Skeleton,
                  settings: MotionSettings | None = None) -> list[tuple[Path, RetargetPlan]]:
    """The shipped retarget configs (ours in ``configs/``, then the reference's examples) whose character joints
    ``skeleton`` has and whose BVH joints ``motion`` has, as plans, the one mapping the most character bones first
    (a six-armed skeleton takes ``six_arms.yaml``, which maps all six arms, over one mapping two)."""
    from amateur_drawings.animate.reference_configs import REFERENCE_CONFIGS_DIR

    names = set(skeleton.names)
    found = []
    for path in [*sorted(CONFIG_DIR.glob("*.yaml")), *sorted((REFERENCE_CONFIGS_DIR / "retarget").glob("*.yaml"))]:
        try:
            plan = plan_for_motion(motion, path, settings)
        except AnimationError:  # the clip lacks its BVH joints
            continue
        if plan.char_joints() <= names:
            found.append((path, plan))
    return sorted(found, key=lambda item: -len(item[1].bones))


def plan_for_character(motion: BvhMotion, skeleton: Skeleton,
                       retarget: str | os.PathLike | RetargetConfig | RetargetPlan | None = None,
                       settings: MotionSettings | None = None) -> RetargetPlan:
    """:func:`plan_for_motion`, checked against the character: with no ``retarget`` given and a default that names
    joints the skeleton lacks (a six-armed character and a human clip), the shipped config that fits best
    (:func:`fitting_plans`), picked with a log line naming it and posed by the "drawn" rules (what was asked for is
    our format's default); otherwise an :class:`AnimationError` naming the missing joints and the configs that fit."""
    plan = plan_for_motion(motion, retarget, settings)
    if retarget is None and not plan.char_joints() <= set(skeleton.names):
        fitting = fitting_plans(motion, skeleton, settings)
        if fitting:
            path, picked = fitting[0]
            logger.warning("%s's default retarget config %r names joints the character lacks; using %s, which fits "
                           "its skeleton (give --retarget to choose)", Path(motion.source).name, plan.name, path)
            return replace(picked, rig_rules="drawn")
    check_character(plan, skeleton, motion, settings)
    return plan


def runtime_unmapped(plan: RetargetPlan, skeleton: Skeleton) -> list[str]:
    """The reference's ``char_runtime_checks``: for ``above``, the target joint is unmapped when the drawing has it
    below the line from joint1 to joint2 (a tadpole figure whose neck points down would flip its face)."""
    removed = []
    for test, target, first, second in plan.runtime_checks:
        if test != "above" or target not in plan.bones:
            continue
        # In y-up coordinates, as the reference tests it.
        a, b, t = (skeleton.position(name) * (1.0, -1.0) for name in (first, second, target))
        test_vector, target_vector = b - a, t - a
        angle = np.arctan2(test_vector[1], test_vector[0])
        if np.sin(-angle) * target_vector[0] + np.cos(-angle) * target_vector[1] < 0:
            logger.info("%s: char_runtime_checks: %s is not above %s-%s in the drawing; not retargeted",
                        plan.source, target, first, second)
            removed.append(target)
    return removed


def retarget(
    prepared: PreparedMotion,
    skeleton: Skeleton,
    projection: Projection = "twisted",
    facing: Facing = "auto",
    frame_indices: np.ndarray | None = None,
    rig_rules: RigRules | None = None,
) -> Retargeted:
    """Pose ``skeleton`` by ``prepared`` for ``frame_indices`` (default: every frame).

    Every mapped bone's BVH segment is projected on its group's plane; bones keep the drawing's lengths; the root
    moves by the BVH root's path on the root group's plane, scaled by the ratio of the root-offset chains' lengths.
    ``rig_rules`` (default: the plan's, i.e. its format's) says how those orientations pose the rig:

    * ``"drawn"``: a mapped bone takes exactly its segment's orientation, plus, where several bones share one
      segment (six arms on two), its drawn angle from their mean; an unmapped bone turns with its parent joint, which
      turns with its first mapped child bone. Lateral root motion on a frontal plane follows the actor's own lateral
      axis; ``facing="auto"`` moves a profile drawing the way it faces.
    * ``"reference"``: AnimatedDrawings' rig (``AnimatedDrawingRig._set_global_orientations``) step for step: a
      mapped bone's turn from the drawing is written as its parent joint's local rotation, less the parent's own
      turn when the parent's bone is mapped too (so an unmapped parent's inherited turn is added: upper arms under
      the unmapped shoulders also take the neck's turn), the last mapped child listed winning; shared segments give
      their bones one orientation; lateral root motion is the reference's sum
      (:attr:`PreparedMotion.reference_lateral`); ``facing="auto"`` moves right."""
    plan = prepared.config
    rules = rig_rules or plan.rig_rules
    if rules not in RIG_RULES:
        raise AnimationError(f"rig rules must be {' or '.join(map(repr, RIG_RULES))}, got {rules!r}")
    check_character(plan, skeleton)
    planes = choose_planes(prepared, projection)
    if facing == "auto":
        direction = "right" if rules == "reference" else facing_of(skeleton)
    else:
        direction = facing
    if direction not in ("left", "right"):
        raise AnimationError(f"facing must be 'auto', 'left' or 'right', got {facing!r}")
    sign = 1.0 if direction == "right" else -1.0
    frames = np.arange(prepared.positions.shape[0]) if frame_indices is None else np.asarray(frame_indices)
    positions3d = prepared.positions[frames]
    num_frames = len(frames)
    unmapped = runtime_unmapped(plan, skeleton)
    bones = {name: pair for name, pair in plan.bones.items() if name not in unmapped}

    rest = skeleton.positions
    fan = fan_offsets(bones, skeleton) if rules == "drawn" else {}
    char_length = sum(float(np.linalg.norm(skeleton.position(b) - skeleton.position(a)))
                      for chain in plan.root_char_chains for a, b in zip(chain, chain[1:]))
    scale = char_length / max(prepared.chain_length, 1e-9)
    path = prepared.root_path[frames] - prepared.root_path[frames[:1]]
    root_offset = project(path, planes[plan.root_group], sign) * scale
    if rules == "reference" and planes[plan.root_group] == "frontal" and prepared.reference_lateral is not None:
        lateral = prepared.reference_lateral[frames] - prepared.reference_lateral[frames[:1]]
        root_offset[:, 0] = sign * lateral * scale
    names = skeleton.names
    rest_angle = np.zeros(len(names))
    delta = np.zeros((num_frames, len(names)))  # each bone's turn from the drawing, per frame
    mapped = np.zeros(len(names), dtype=bool)
    for child, name in enumerate(names):
        parent = int(skeleton.parents[child])
        if parent < 0:
            continue
        vector = rest[child] - rest[parent]
        rest_angle[child] = np.arctan2(vector[1], vector[0])
        if name not in bones or np.linalg.norm(vector) < 1e-9:
            continue
        segment, degenerate = bone_segment(prepared, positions3d, bones[name], planes[plan.plane_group_of_bone(name)],
                                           sign)
        angle = np.arctan2(segment[:, 1], segment[:, 0]) + fan.get(name, 0.0)
        delta[:, child] = np.where(degenerate, 0.0, angle - rest_angle[child])
        mapped[child] = True
    root_index = int(np.flatnonzero(skeleton.parents < 0)[0])
    if rules == "reference":
        out = _reference_rig(skeleton, delta, mapped, rest[root_index] + root_offset)
        draw_order = _draw_order(prepared, skeleton, positions3d, planes, sign)
        return Retargeted(joint_positions=out, draw_order=draw_order, frame_time_s=prepared.frame_time_s,
                          planes=planes, facing=direction, root_offset=root_offset, unmapped=tuple(unmapped),
                          rig_rules=rules, retarget=plan.source)
    # A joint turns with its first mapped child bone, else with its parent joint.
    joint_turn = np.zeros((num_frames, len(names)))
    for joint in range(len(names)):
        children = [c for c in range(len(names)) if int(skeleton.parents[c]) == joint and mapped[c]]
        parent = int(skeleton.parents[joint])
        if children:
            joint_turn[:, joint] = delta[:, children[0]]
        elif parent >= 0:
            joint_turn[:, joint] = joint_turn[:, parent]
    out = np.zeros((num_frames, len(names), 2))
    out[:, root_index] = rest[root_index] + root_offset
    for child in range(len(names)):
        parent = int(skeleton.parents[child])
        if parent < 0:
            continue
        vector = rest[child] - rest[parent]
        turn = delta[:, child] if mapped[child] else joint_turn[:, parent]
        cos, sin = np.cos(turn), np.sin(turn)
        out[:, child] = out[:, parent] + np.stack([cos * vector[0] - sin * vector[1],
                                                   sin * vector[0] + cos * vector[1]], axis=1)
    draw_order = _draw_order(prepared, skeleton, positions3d, planes, sign)
    return Retargeted(joint_positions=out, draw_order=draw_order, frame_time_s=prepared.frame_time_s, planes=planes,
                      facing=direction, root_offset=root_offset, unmapped=tuple(unmapped), rig_rules=rules,
                      retarget=plan.source)


def _reference_rig(skeleton: Skeleton, turn: np.ndarray, mapped: np.ndarray, root: np.ndarray) -> np.ndarray:
    """``(F, J, 2)`` joint positions by the reference's rig rule, from each bone's turn from the drawing ``(F, J)``
    (mapped bones only) and the root's path ``(F, 2)``. Each joint carries a local rotation, zero unless a mapped
    child bone writes it: the child's turn, less the joint's own turn when its bone is mapped (the last child in the
    skeleton's order writes last); a joint's world rotation is the sum of its ancestors' and its own, and turns the
    offsets of its children. Angles here are in screen axes (y down), the reference's mirrored: the rule is the
    same."""
    parents = skeleton.parents
    local = np.zeros_like(turn)
    for child in range(len(parents)):  # parents first, siblings in the file's order
        parent = int(parents[child])
        if parent >= 0 and mapped[child]:
            local[:, parent] = turn[:, child] - (turn[:, parent] if mapped[parent] else 0.0)
    world = np.zeros_like(turn)
    out = np.zeros(turn.shape + (2,))
    for joint in range(len(parents)):
        parent = int(parents[joint])
        if parent < 0:
            world[:, joint], out[:, joint] = local[:, joint], root
            continue
        world[:, joint] = world[:, parent] + local[:, joint]
        vector = skeleton.positions[joint] - skeleton.positions[parent]
        cos, sin = np.cos(world[:, parent]), np.sin(world[:, parent])
        out[:, joint] = out[:, parent] + np.stack([cos * vector[0] - sin * vector[1],
                                                   sin * vector[0] + cos * vector[1]], axis=1)
    return out


def bone_segment(prepared: PreparedMotion, positions3d: np.ndarray, pair: tuple[str, str], plane: Plane,
                 sign: float) -> tuple[np.ndarray, np.ndarray]:
    """``(F, 2)`` screen vector of the BVH segment ``pair`` on ``plane``, and where it is degenerate (the segment
    points at the viewer: no 2D orientation; the bone then keeps the drawing's)."""
    start, end = (prepared.motion.joint_index(joint) for joint in pair)
    segment3d = positions3d[:, end] - positions3d[:, start]
    segment = project(segment3d, plane, sign)
    degenerate = np.linalg.norm(segment, axis=1) < 1e-3 * np.maximum(np.linalg.norm(segment3d, axis=1), 1e-9)
    return segment, degenerate


def reference_orientations_deg(prepared: PreparedMotion, planes: dict[str, Plane]) -> dict[str, np.ndarray]:
    """Per mapped character bone, the BVH segment's orientation as the reference's retargeter reports it
    (``char_joint_to_orientation``: degrees counter-clockwise from +Y, y up, the character facing right), every
    frame: for the side-by-side check against the reference."""
    plan = prepared.config
    out = {}
    for name, pair in plan.bones.items():
        segment, _ = bone_segment(prepared, prepared.positions, pair, planes[plan.plane_group_of_bone(name)], 1.0)
        out[name] = (np.degrees(np.arctan2(-segment[:, 1], segment[:, 0])) - 90.0) % 360.0
    return out


def fan_offsets(bones: dict[str, tuple[str, str]], skeleton: Skeleton) -> dict[str, float]:
    """For character bones that share one BVH segment (six arms on two), each bone's drawn angle from their
    circular mean: added to the segment's orientation, the limbs keep the drawing's fan instead of lying on top of
    one another (the reference gives them all the segment's orientation)."""
    shared: dict[tuple[str, str], list[str]] = {}
    for name, pair in bones.items():
        shared.setdefault(tuple(pair), []).append(name)  # type: ignore[arg-type]
    offsets: dict[str, float] = {}
    for names in shared.values():
        if len(names) < 2:
            continue
        angles = []
        for name in names:
            child = skeleton.index(name)
            vector = skeleton.positions[child] - skeleton.positions[int(skeleton.parents[child])]
            angles.append(np.arctan2(vector[1], vector[0]))
        mean = np.arctan2(np.mean(np.sin(angles)), np.mean(np.cos(angles)))
        for name, angle in zip(names, angles):
            offsets[name] = float(np.angle(np.exp(1j * (angle - mean))))
    return offsets


def draw_group_members(plan: RetargetPlan, skeleton: Skeleton) -> list[list[int]]:
    """Per draw group, the skeleton joints (bones) it draws: its ``char_joints``, plus every bone no group names,
    with the group of its nearest named ancestor (the first group when it has none)."""
    members = [[skeleton.index(name) for name in group.char_joints] for group in plan.draw_groups]
    owner = {joint: g for g, joints in enumerate(members) for joint in joints}
    for joint in range(len(skeleton.names)):
        if skeleton.parents[joint] < 0 or joint in owner:
            continue
        ancestor = int(skeleton.parents[joint])
        while ancestor >= 0 and ancestor not in owner:
            ancestor = int(skeleton.parents[ancestor])
        group = owner.get(ancestor, 0)
        members[group].append(joint)
        owner[joint] = group
    return members


def _draw_order(prepared: PreparedMotion, skeleton: Skeleton, positions3d: np.ndarray, planes: dict[str, Plane],
                sign: float) -> np.ndarray:
    """Back-to-front bones per frame, as the reference orders them: draw groups by the mean depth of their BVH depth
    drivers (each in its own group's view), and within a group its bones in the listed order when that depth is in
    front of the plane, reversed when behind."""
    plan = prepared.config
    members = draw_group_members(plan, skeleton)
    depth = np.zeros((positions3d.shape[0], len(plan.draw_groups)))
    for g, group in enumerate(plan.draw_groups):
        for driver in group.drivers:
            plane = planes[plan.plane_group_of_joint(driver, f"char_bodypart_groups[{g}].bvh_depth_drivers")]
            depth[:, g] += view_depth(positions3d[:, prepared.motion.joint_index(driver)], plane, sign)
        depth[:, g] /= len(group.drivers)
    order = np.argsort(depth, axis=1, kind="stable")
    total = sum(len(m) for m in members)
    out = np.empty((len(depth), total), dtype=np.int64)
    for f in range(len(depth)):
        sequence: list[int] = []
        for g in order[f]:
            sequence.extend(members[g] if depth[f, g] > 0 else members[g][::-1])
        out[f] = sequence
    return out


def resample_indices(num_frames: int, frame_time_s: float, fps: float, max_frames: int | None = None) -> np.ndarray:
    """Source frame per output frame at ``fps`` (nearest in time), so playback speed is the capture's."""
    fps = check_fps(fps, "animate: frame rate")
    if max_frames is not None:
        max_frames = checked_int(max_frames, "animate: --max-frames", 1, MAX_OUTPUT_FRAMES)
    duration = num_frames * frame_time_s
    count = duration * fps + 1e-9
    if max_frames is not None:
        count = min(count, max_frames)
    if not count < MAX_OUTPUT_FRAMES + 1:
        raise LimitError(f"animate: {num_frames} frames of {frame_time_s:g} s at {fps:g} fps make {count:.4g} output "
                         f"frames, above the limit of {MAX_OUTPUT_FRAMES:,} (pass --max-frames or lower the rate)")
    count = max(1, int(np.floor(count)))
    times = np.arange(count) / fps
    return np.clip(np.round(times / frame_time_s).astype(np.int64), 0, num_frames - 1)
