"""Our own retarget format (YAML in ``amateur_drawings/animate/configs/``, one a BVH skeleton): the pydantic model
:class:`RetargetConfig`, the shipped configs, the one a clip takes (:func:`config_for_motion`) and one derived from
standard joint names (:func:`auto_config`). :func:`~amateur_drawings.animate.retarget_plan.plan_from_config` turns a
config into the :class:`~amateur_drawings.animate.retarget_plan.RetargetPlan` retargeting runs by.

Kept apart from :mod:`.retarget_plan` so that an ``animate`` job with a shipped clip and no ``--retarget`` imports no
pydantic: the shipped configs' plans are also stored, validated, in ``configs/plans.json`` (:func:`shipped_plans`,
checked against the YAML files by hash; :func:`write_shipped_plans` rewrites it, a test checks it is current).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from dataclasses import asdict
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, ValidationError

from amateur_drawings.animate.bvh import BvhMotion
from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.reference_configs import CharBodypartGroup
from amateur_drawings.animate.retarget_plan import CONFIG_DIR, SHIPPED_PLANS_FILE, plan_from_config
from amateur_drawings.animate.rig_rules import RigRules
from amateur_drawings.config.base import StrictModel
from amateur_drawings.config.loader import read_yaml_file
from amateur_drawings.errors import ConfigError
from amateur_drawings.util.fileio import atomic_write_text

#: BVH joints of one limb, root first (shoulder, elbow, wrist).
LimbChain = Annotated[tuple[str, ...], Field(min_length=2)]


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


def shipped_config_joints(config: RetargetConfig) -> list[str]:
    """The BVH joints a config names, sorted (what :func:`config_for_motion` matches a clip's joints against)."""
    return sorted(_config_joints(config))


def write_shipped_plans(path: str | os.PathLike = SHIPPED_PLANS_FILE) -> Path:
    """Rewrite ``configs/plans.json``: per shipped config, its file's SHA-256, its BVH joints and its plan (as
    :func:`~amateur_drawings.animate.retarget_plan.shipped_plans` reads them back)."""
    entries = {}
    for config_path in sorted(CONFIG_DIR.glob("*.yaml")):
        config = load_retarget_config(config_path)
        entries[config_path.name] = {"sha256": hashlib.sha256(config_path.read_bytes()).hexdigest(),
                                     "joints": shipped_config_joints(config),
                                     "plan": asdict(plan_from_config(config))}
    text = json.dumps({"format": 1, "configs": entries}, indent=1, sort_keys=True) + "\n"
    return atomic_write_text(path, text)
