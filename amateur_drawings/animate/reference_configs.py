"""Readers for the AnimatedDrawings reference project's four config kinds, accepting its files unchanged.

* character (``char_cfg.yaml``: ``width``, ``height``, ``skeleton``) is read by
  :func:`amateur_drawings.animate.character.load_character`, which takes any joint names and count;
* motion (``filepath``, ``start_frame_idx``, ``end_frame_idx``, ``frame_time``, ``groundplane_joint``,
  ``forward_perp_joint_vectors``, ``scale``, ``up``): :func:`load_motion_config`;
* retarget (``char_starting_location``, ``bvh_projection_bodypart_groups``, ``char_bodypart_groups``,
  ``char_bvh_root_offset``, ``char_joint_bvh_joints_mapping``, ``char_runtime_checks``):
  :func:`load_reference_retarget`;
* MVC scene (``scene``, ``view``, ``controller`` over the reference's ``mvc_base_cfg.yaml`` defaults):
  :func:`load_mvc_config`.

YAML is read safely: the ``!!python/tuple`` tag the reference's retarget files carry becomes a list, and no other
Python tag is constructed. Every problem is one :class:`~amateur_drawings.errors.ConfigError` line naming the file
and the key (``six_arms.yaml: char_bodypart_groups[1].bvh_depth_drivers: ...``).

Relative paths inside these files resolve as the reference's users expect (:func:`resolve_reference_path`): from
the current directory, then from the reference's root, found from the config file's own location, then the shipped
copies of the reference's ``examples/`` files (:data:`EXAMPLE_FOLDERS`); the assets the reference ships and we do
not are replaced by stand-ins (:data:`STAND_INS`) only when asked, with a warning naming both files.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field

from amateur_drawings.config.base import StrictModel
from amateur_drawings.config.loader import _read_yaml_mapping, _YamlLoader, validate
from amateur_drawings.errors import ConfigError
from amateur_drawings.safety.limits import MAX_SIDE_PX, check_frame_size
from amateur_drawings.sample_data import CHARACTERS_DIR, MOTIONS_DIR, SAMPLE_DATA_DIR

logger = logging.getLogger(__name__)

#: The reference's example configs (``motion/``, ``retarget/``, ``mvc/``, its README), MIT-licensed (notice beside).
REFERENCE_CONFIGS_DIR = SAMPLE_DATA_DIR / "reference_configs"
#: Where the reference root's ``examples/`` sub-folders live in this package.
EXAMPLE_FOLDERS: dict[str, Path] = {
    "examples/config": REFERENCE_CONFIGS_DIR,
    "examples/characters": CHARACTERS_DIR,
    "examples/bvh": MOTIONS_DIR,
}
#: Reference example assets that are not shipped here, and what stands in for them when asked (``--stand-ins``; a
#: warning names both).
#: char5 and char6 are the reference's six-armed and four-legged drawings; ours are edited copies of char1 and
#: char3 (``reference_configs/characters/``, made by ``tests/data/make_reference_characters.py``). jesse_dance is
#: a Rokoko capture; the stand-in (``reference_configs/bvh/mixamo_style.bvh``) is a Y-up, centimetre, Mixamo-named
#: clip written by ``tests/data/motions/make_mixamo_style.py``.
STAND_INS: dict[str, Path] = {
    "examples/characters/char5": REFERENCE_CONFIGS_DIR / "characters" / "six_arms",
    "examples/characters/char6": REFERENCE_CONFIGS_DIR / "characters" / "four_legs",
    "examples/bvh/rokoko/jesse_dance.bvh": REFERENCE_CONFIGS_DIR / "bvh" / "mixamo_style.bvh",
}


# --- YAML ----------------------------------------------------------------------------------------------------


class _ReferenceYamlLoader(_YamlLoader):
    """The project's safe loader plus the one Python tag the reference writes: ``!!python/tuple`` (a list here)."""


_ReferenceYamlLoader.add_constructor(
    "tag:yaml.org,2002:python/tuple", lambda loader, node: loader.construct_sequence(node, deep=True))


def read_reference_yaml(path: str | os.PathLike) -> dict:
    """The mapping in a reference config file; :class:`ConfigError` naming the file (and line) for anything else."""
    return _read_yaml_mapping(Path(path), _ReferenceYamlLoader)


# --- Models --------------------------------------------------------------------------------------------------

JointPair = Annotated[tuple[str, str], Field(description="[from joint, to joint]")]
UpAxis = Literal["+x", "-x", "+y", "-y", "+z", "-z"]


class MotionConfig(StrictModel):
    """A reference motion config. ``up`` may be left out here (the reference requires it): it is then detected."""

    filepath: str
    start_frame_idx: int = Field(0, ge=0)
    #: Exclusive end, as the reference slices ``frames[start:end]``; null (or 0): the last frame.
    end_frame_idx: int | None = Field(None, ge=0)
    frame_time: float | None = Field(None, gt=0)
    groundplane_joint: str
    forward_perp_joint_vectors: list[JointPair] = Field(min_length=1)
    scale: float = Field(gt=0)
    #: The reference supports "+y" and "+z"; the other axes are accepted here too.
    up: UpAxis | None = None


class ProjectionGroup(StrictModel):
    bvh_joint_names: list[str] = Field(min_length=1)
    name: str
    #: ``saggital`` is the reference code's spelling, ``sagittal`` its README's; both are accepted.
    #: ``limb_pca`` is ours: PCA of each limb's joints relative to its first joint (see retarget.limb_plane).
    method: Literal["frontal", "sagittal", "saggital", "pca", "limb_pca"]


class CharBodypartGroup(StrictModel):
    bvh_depth_drivers: list[str] = Field(min_length=1)
    char_joints: list[str] = Field(min_length=1)


class CharBvhRootOffset(StrictModel):
    bvh_projection_bodypart_group_for_offset: str
    bvh_joints: list[Annotated[list[str], Field(min_length=1)]] = Field(min_length=1)
    char_joints: list[Annotated[list[str], Field(min_length=1)]] = Field(min_length=1)


RuntimeCheck = Annotated[tuple[Literal["above"], str, str, str], Field(description="[above, target, joint1, joint2]")]


class ReferenceRetargetConfig(StrictModel):
    """A reference retarget config: which BVH joints drive which character bones, planes, draw order."""

    char_starting_location: tuple[float, float, float]
    bvh_projection_bodypart_groups: list[ProjectionGroup] = Field(min_length=1)
    char_bodypart_groups: list[CharBodypartGroup] = Field(min_length=1)
    char_bvh_root_offset: CharBvhRootOffset
    char_joint_bvh_joints_mapping: dict[str, JointPair] = Field(min_length=1)
    char_runtime_checks: list[RuntimeCheck] = Field(default_factory=list)


class AnimatedCharacterEntry(StrictModel):
    character_cfg: str
    motion_cfg: str
    retarget_cfg: str


class SceneSection(StrictModel):
    ADD_FLOOR: bool = False
    ADD_AD_RETARGET_BVH: bool = False
    ANIMATED_CHARACTERS: list[AnimatedCharacterEntry] = Field(min_length=1)


Unit = Annotated[float, Field(ge=0.0, le=1.0)]


class ViewSection(StrictModel):
    CLEAR_COLOR: tuple[Unit, Unit, Unit, Unit] = (1.0, 1.0, 1.0, 0.0)
    BACKGROUND_IMAGE: str | None = None
    WINDOW_DIMENSIONS: tuple[Annotated[int, Field(gt=0, le=MAX_SIDE_PX)], Annotated[int, Field(gt=0, le=MAX_SIDE_PX)]] = (
        500, 500)
    DRAW_AD_RIG: bool = False
    DRAW_AD_TXTR: bool = True
    DRAW_AD_COLOR: bool = False
    DRAW_AD_MESH_LINES: bool = False
    USE_MESA: bool = False
    CAMERA_POS: tuple[float, float, float] = (0.0, 0.7, 2.0)
    CAMERA_FWD: tuple[float, float, float] = (0.0, 0.5, 2.0)


class ControllerSection(StrictModel):
    MODE: Literal["interactive", "video_render"] = "interactive"
    KEYBOARD_TIMESTEP: float = Field(0.0333, gt=0)
    OUTPUT_VIDEO_PATH: str | None = "./output_video.mp4"
    OUTPUT_VIDEO_CODEC: str | None = "avc1"
    FRAME_TIME: float | None = Field(None, gt=0)


class MvcConfig(StrictModel):
    """An MVC scene config with the reference's ``mvc_base_cfg.yaml`` defaults under it."""

    scene: SceneSection
    view: ViewSection = ViewSection()
    controller: ControllerSection = ControllerSection()
    #: Ours (the reference reads only the three sections, so the file stays the reference's): the rules the scene's
    #: characters are posed by (rig_rules.RigRules); None: "reference".
    rig_rules: Literal["reference", "drawn"] | None = None

    def output_path(self) -> str | None:
        """The video the reference would write: only ``video_render`` scenes write one."""
        return self.controller.OUTPUT_VIDEO_PATH if self.controller.MODE == "video_render" else None


def load_motion_config(path: str | os.PathLike) -> MotionConfig:
    return validate(read_reference_yaml(path), MotionConfig, path)


def load_reference_retarget(path: str | os.PathLike) -> ReferenceRetargetConfig:
    config = validate(read_reference_yaml(path), ReferenceRetargetConfig, path)
    names = [group.name for group in config.bvh_projection_bodypart_groups]
    offset_group = config.char_bvh_root_offset.bvh_projection_bodypart_group_for_offset
    if offset_group not in names:
        raise ConfigError(f"{path}: char_bvh_root_offset.bvh_projection_bodypart_group_for_offset: {offset_group!r} "
                          f"is not a bvh_projection_bodypart_groups name ({', '.join(names)})")
    return config


def load_mvc_config(path: str | os.PathLike) -> MvcConfig:
    tree = read_reference_yaml(path)
    for section in ("view", "controller"):
        if tree.get(section) is None:  # an empty section (``view:``) keeps the base values
            tree.pop(section, None)
    config = validate(tree, MvcConfig, path)
    check_frame_size(*config.view.WINDOW_DIMENSIONS, f"{path}: view.WINDOW_DIMENSIONS")
    return config


def is_reference_retarget(path: str | os.PathLike) -> bool:
    """Whether a retarget YAML is in the reference's format (rather than ours, amateur_drawings/animate/configs)."""
    try:
        return "char_joint_bvh_joints_mapping" in read_reference_yaml(path)
    except ConfigError:
        return False


# --- Paths ---------------------------------------------------------------------------------------------------


def reference_example(text: str) -> Path | None:
    """A path written as in the reference's tree (``examples/config/mvc/six_arms_example.yaml``) when no such file is
    here: its shipped copy, or None."""
    if Path(text).exists() or not Path(os.path.normpath(text)).as_posix().startswith("examples/"):
        return None
    try:
        return resolve_reference_path(text, "<command line>", "path")
    except ConfigError:
        return None


def _roots(source: str | os.PathLike) -> list[Path]:
    """The folders a relative path in ``source`` may be written from, after the current directory: the file's own
    folder and each one above it, nearest first. Inside a checkout of the reference one of them is its root (the
    folder holding ``animated_drawings/`` and ``examples/``), from which the reference resolves every path."""
    folder = Path(source).resolve().parent if Path(source).is_file() else None
    return [] if folder is None else [folder, *folder.parents]


def resolve_reference_path(text: str, source: str | os.PathLike, key: str, must_exist: bool = True,
                           stand_ins: bool = False) -> Path:
    """Resolve a path written in a reference config as its users expect. In order: as given (absolute, or from the
    current directory, as the reference first looks); from the folder of ``source`` (the config naming it) or the
    nearest folder above it that has it (so a scene inside a checkout of the reference finds the files beside it
    from anywhere, as the reference does from its root); the shipped copies of the reference's own ``examples/``
    files (:data:`EXAMPLE_FOLDERS`, the same bytes). The project's stand-ins (:data:`STAND_INS`) only when
    ``stand_ins`` is asked for, with a warning naming both files.

    ``source`` and ``key`` name the config file and the key in the :class:`ConfigError` when nothing is found,
    which says where it looked (and that a stand-in exists, when one does).
    """
    path = Path(os.path.expanduser(text))
    if path.exists():
        return path
    if path.is_absolute():
        if must_exist:
            raise ConfigError(f"{source}: {key}: {text!r} not found")
        return path
    roots = _roots(source)
    for root in roots:
        if (root / path).exists():
            return root / path
    relative = Path(os.path.normpath(text)).as_posix()
    for prefix, folder in EXAMPLE_FOLDERS.items():
        if relative.startswith(prefix + "/"):
            candidate = folder / Path(relative).relative_to(prefix)
            if candidate.exists():
                return candidate
    stand_in = _stand_in(relative)
    if stand_in is not None and stand_ins:
        logger.warning("%s: %s %r is not here; using the project's stand-in %s", source, key, text, stand_in)
        return stand_in
    if not must_exist:
        return path
    looked = ["the current directory"]
    if roots:
        looked.append(f"{roots[0]} and the folders above it")
    looked.append("the shipped copies of the reference's examples")
    hint = (f"; the project has a stand-in for it ({stand_in}): pass --stand-ins (Python: stand_ins=True) to use "
            "it" if stand_in is not None else "")
    raise ConfigError(f"{source}: {key}: {text!r} not found (looked in {', '.join(looked)}){hint}")


def _stand_in(relative: str) -> Path | None:
    """The project's stand-in for a reference example path it does not ship (:data:`STAND_INS`), if any."""
    for prefix, stand_in in STAND_INS.items():
        if relative == prefix or relative.startswith(prefix + "/"):
            replaced = stand_in / Path(relative).relative_to(prefix) if relative != prefix else stand_in
            if replaced.exists():
                return replaced
    return None
