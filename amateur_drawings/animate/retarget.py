"""Motion retargeting with twisted perspective (paper, Animation), for any character skeleton.

What drives what is a :class:`~amateur_drawings.animate.retarget_plan.RetargetPlan` (:mod:`.retarget_plan`: the
reference's retarget files and our own format); how the orientations pose the rig is one of the two rule sets of
:mod:`.rig_rules`. This module prepares the clip (:func:`prepare_motion`), chooses each group's plane
(:func:`choose_planes`), measures each bone's turn and the root's path, orders the draw passes and resamples the
clip to a frame rate.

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
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Literal, Sequence

import numpy as np

from amateur_drawings.animate.bvh import BvhMotion, detect_up_axis, up_axis_rotation
from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.retarget_plan import (
    MotionSettings, RetargetPlan, check_plan_joints, as_plan, check_character, draw_group_members, runtime_unmapped,
)
from amateur_drawings.animate.rig import Skeleton
from amateur_drawings.animate.rig_rules import RIG_RULES, RigRules, drawn_rig, facing_of, fan_offsets, reference_rig
from amateur_drawings.safety.limits import MAX_OUTPUT_FRAMES, LimitError, check_fps, checked_int

if TYPE_CHECKING:
    from amateur_drawings.animate.retarget_config import RetargetConfig

logger = logging.getLogger(__name__)

Projection = Literal["twisted", "single"]
Facing = Literal["auto", "left", "right"]
Plane = Literal["frontal", "sagittal"]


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
    check_plan_joints(plan, motion)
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


def project(points: np.ndarray, plane: Plane, facing_sign: float) -> np.ndarray:
    """``(..., 3)`` -> ``(..., 2)`` screen coordinates (y down) on the given plane."""
    if plane == "frontal":
        return np.stack([-points[..., 2], -points[..., 1]], axis=-1)
    return np.stack([facing_sign * points[..., 0], -points[..., 1]], axis=-1)


def view_depth(points: np.ndarray, plane: Plane, facing_sign: float) -> np.ndarray:
    """Distance towards the viewer of that plane's view (larger = nearer, drawn later)."""
    return points[..., 0] if plane == "frontal" else facing_sign * points[..., 2]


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
    pose_rig = reference_rig if rules == "reference" else drawn_rig
    out = pose_rig(skeleton, delta, mapped, rest[root_index] + root_offset)
    draw_order = _draw_order(prepared, skeleton, positions3d, planes, sign)
    return Retargeted(joint_positions=out, draw_order=draw_order, frame_time_s=prepared.frame_time_s, planes=planes,
                      facing=direction, root_offset=root_offset, unmapped=tuple(unmapped), rig_rules=rules,
                      retarget=plan.source)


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
