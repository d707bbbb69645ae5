"""What drives what in retargeting: the :class:`RetargetPlan` (character bone -> two BVH joints, BVH joints grouped
by projection plane, character bones grouped into draw passes ordered by the depth of BVH "depth driver" joints, the
chains that scale the root motion), and the formats it is read from.

The AnimatedDrawings reference's retarget files become plans through :func:`plan_from_reference`; our own shorter
format (:class:`~amateur_drawings.animate.retarget_config.RetargetConfig`, YAML in ``configs/``, or derived from
standard joint names by :func:`~amateur_drawings.animate.retarget_config.auto_config`) through
:func:`plan_from_config`, the shipped configs' plans read back from ``configs/plans.json`` (:func:`shipped_plans`)
without pydantic. :func:`plan_for_character` picks and checks a plan for one character and clip;
:mod:`amateur_drawings.animate.retarget` poses the character by it.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from amateur_drawings.animate.bvh import BvhMotion
from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.rig import Skeleton
from amateur_drawings.animate.rig_rules import RigRules
from amateur_drawings.errors import AmateurDrawingsError
from amateur_drawings.util.fileio import read_bounded_text

if TYPE_CHECKING:
    from amateur_drawings.animate.retarget_config import RetargetConfig

logger = logging.getLogger(__name__)

CONFIG_DIR = Path(__file__).with_name("configs")
#: The shipped configs' plans, validated (:func:`shipped_plans`; written by
#: :func:`~amateur_drawings.animate.retarget_config.write_shipped_plans`).
SHIPPED_PLANS_FILE = CONFIG_DIR / "plans.json"

#: Bones (named by their child joint) that always take the frontal projection: in a side view the shoulder and hip
#: girdles have almost no length to orient.
GIRDLE_BONES = ("right_shoulder", "left_shoulder", "right_hip", "left_hip")
ARM_BONES = ("right_elbow", "right_hand", "left_elbow", "left_hand")
LEG_BONES = ("right_knee", "right_foot", "left_knee", "left_foot")
TRUNK_BONES = ("torso", "neck")


def plan_for_motion(
    motion: BvhMotion,
    retarget: str | os.PathLike | RetargetConfig | RetargetPlan | None = None,
    settings: MotionSettings | None = None,
) -> RetargetPlan:
    """The plan for ``motion``: ``retarget`` as given (a plan, our config, or a YAML file in either format: the
    reference's is recognised by its ``char_joint_bvh_joints_mapping``), else the shipped config whose joints the
    motion has, else one derived from its joint names. A reference config without a motion config's
    ``forward_perp_joint_vectors`` takes the shoulder and hip pairs of the motion's own config."""
    if retarget is None:
        plan = default_plan(motion)
    elif isinstance(retarget, RetargetPlan):
        plan = retarget
    else:
        from amateur_drawings.animate.reference_configs import (
            is_reference_retarget, load_reference_retarget, reference_example,
        )
        from amateur_drawings.animate.retarget_config import RetargetConfig, config_for_motion

        if isinstance(retarget, (str, os.PathLike)):
            retarget = reference_example(str(retarget)) or retarget
        if isinstance(retarget, RetargetConfig):
            plan = plan_from_config(retarget)
        elif is_reference_retarget(retarget):
            plan = plan_from_reference(load_reference_retarget(retarget), str(retarget))
        else:
            plan = replace(plan_from_config(config_for_motion(motion, retarget)), source=str(retarget))
    if settings is not None and settings.forward_pairs:
        plan = replace(plan, forward_pairs=settings.forward_pairs)
    if not plan.forward_pairs:
        plan = replace(plan, forward_pairs=default_plan(motion).forward_pairs)
    check_plan_joints(plan, motion)
    return plan


def default_plan(motion: BvhMotion) -> RetargetPlan:
    """The plan of the first shipped config whose BVH joints the motion has (``configs/``, by file name), else of the
    config derived from its joint names (:func:`~amateur_drawings.animate.retarget_config.auto_config`). A shipped
    config's plan comes from :func:`shipped_plans` while its file is the one the plan was made from."""
    names = set(motion.joint_names)
    stored = shipped_plans()
    for path in sorted(CONFIG_DIR.glob("*.yaml")):
        entry = stored.get(path.name)
        if entry is not None and entry[0] == hashlib.sha256(path.read_bytes()).hexdigest():
            joints, plan = entry[1], entry[2]
        else:
            from amateur_drawings.animate.retarget_config import load_retarget_config, shipped_config_joints

            config = load_retarget_config(path)
            joints, plan = frozenset(shipped_config_joints(config)), plan_from_config(config)
        if joints <= names:
            return plan
    from amateur_drawings.animate.retarget_config import auto_config

    return plan_from_config(auto_config(motion))


@lru_cache(maxsize=1)
def shipped_plans() -> dict[str, tuple[str, frozenset[str], RetargetPlan]]:
    """``configs/plans.json``: per shipped config file name, (its SHA-256, its BVH joints, its plan); empty when the
    file is missing or unreadable (then every config is validated from its YAML)."""
    try:
        data = json.loads(read_bounded_text(SHIPPED_PLANS_FILE, "shipped plans file"))
        return {name: (entry["sha256"], frozenset(entry["joints"]), plan_from_dict(entry["plan"]))
                for name, entry in data["configs"].items()}
    except (AmateurDrawingsError, ValueError, KeyError, TypeError) as error:
        logger.warning("%s: not used (%s); the shipped retarget configs are validated from their YAML files",
                       SHIPPED_PLANS_FILE, error)
        return {}


def plan_from_dict(data: dict) -> RetargetPlan:
    """A plan from ``dataclasses.asdict(plan)`` read back from JSON (lists back to tuples)."""
    pairs = lambda rows: tuple(tuple(row) for row in rows)  # noqa: E731
    return RetargetPlan(
        name=data["name"], bones={joint: tuple(pair) for joint, pair in data["bones"].items()},
        groups=tuple(PlanGroup(g["name"], g["method"], tuple(g["joints"]), pairs(g["limbs"]), g["fixed"])
                     for g in data["groups"]),
        draw_groups=tuple(DrawGroup(tuple(g["char_joints"]), tuple(g["drivers"])) for g in data["draw_groups"]),
        root_bvh_chains=pairs(data["root_bvh_chains"]), root_char_chains=pairs(data["root_char_chains"]),
        root_group=data["root_group"], forward_pairs=pairs(data["forward_pairs"]),
        runtime_checks=pairs(data["runtime_checks"]), bone_groups=dict(data["bone_groups"]),
        start_location=tuple(float(v) for v in data["start_location"]), up=data["up"], root_joint=data["root_joint"],
        source=data["source"], rig_rules=data["rig_rules"],
    )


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


def as_plan(config: RetargetConfig | RetargetPlan) -> RetargetPlan:
    return config if isinstance(config, RetargetPlan) else plan_from_config(config)


def check_plan_joints(plan: RetargetPlan, motion: BvhMotion) -> None:
    missing = sorted(plan.bvh_joints() - set(motion.joint_names))
    if missing:
        raise AnimationError(f"{plan.source}: retarget config {plan.name!r} names BVH joints that {motion.source} "
                             f"lacks: {', '.join(missing)}")


def bone_class(joint: str) -> str:
    if joint in GIRDLE_BONES:
        return "girdle"
    if joint in ARM_BONES:
        return "arms"
    if joint in LEG_BONES:
        return "legs"
    return "trunk"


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
