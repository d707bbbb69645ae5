"""BVH motion files: a tolerant parser, vectorised forward kinematics, and the clip's up axis and units.

Real-world BVH files differ in ways this parser accepts: any channel order per joint, position channels on any
joint (not only the root), tabs and repeated spaces, ``Frame Time`` with or without a space before the colon, and
namespaced joint names such as ``mixamorig:Hips`` (the prefix is dropped from :attr:`BvhMotion.joint_names`, kept in
:attr:`BvhMotion.raw_joint_names`). End Sites become joints named ``<parent>_end`` with no channels.

Conventions: rotations are in degrees; a joint whose channels read ``Zrotation Xrotation Yrotation`` has local
rotation ``Rz @ Rx @ Ry`` (column vectors, as the format specifies). Position channels replace the matching
component of the joint's OFFSET (the usual reading: the root's OFFSET is normally zero, and exporters that animate
other joints' translation write the full local translation).

Speed: the MOTION block is read in one call of numpy's C text reader (a file it refuses is read again line by line
only to name the faulty line), and forward kinematics runs on component-major ``(3, 3, J, F)`` arrays, one batch per
tree depth, so a clip costs a few milliseconds (``python bench/bench_animate.py``).

Up axis and units: detected from the motion itself, the head above the feet across the frames after forward
kinematics (:func:`detect_up_axis`), and from the skeleton's size (:func:`detect_units`), each with a logged warning
when the evidence is weak. Retargeting takes a motion config's ``up`` over the detection, and is unit-free (bone
directions and leg-length ratios), so the units only name the clip's scale.
"""

from __future__ import annotations

import io
import logging
import math
import os
import re
from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np

from amateur_drawings.animate.errors import BvhError
from amateur_drawings.safety.limits import (MAX_BVH_DEPTH, MAX_BVH_FILE_BYTES, MAX_BVH_JOINT_FRAMES, MAX_BVH_JOINTS,
                                            LimitError)
from amateur_drawings.util.fileio import read_bounded_bytes

logger = logging.getLogger(__name__)

_CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CHANNEL_LOOKUP = {name.lower(): name for name in _CHANNEL_NAMES}


def strip_namespace(name: str) -> str:
    """``mixamorig:LeftArm`` -> ``LeftArm``; names without a ``prefix:`` are returned as they are."""
    return name.rsplit(":", 1)[-1] if ":" in name else name


@dataclass(frozen=True, eq=False)
class BvhMotion:
    """A parsed clip. Joint arrays are in depth-first file order, so every parent precedes its children."""

    #: Joint names without namespace prefixes (End Sites as ``<parent>_end``).
    joint_names: tuple[str, ...]
    #: Joint names as written in the file.
    raw_joint_names: tuple[str, ...]
    #: ``(J,)`` int64 index of each joint's parent; -1 for the root.
    parents: np.ndarray
    #: ``(J, 3)`` float64 rest offsets from the parent, in file units.
    offsets: np.ndarray
    #: Per joint, its channel names in file order (``()`` for End Sites).
    channels: tuple[tuple[str, ...], ...]
    #: ``(J,)`` int64 column of each joint's first channel in :attr:`frames`.
    channel_starts: np.ndarray
    #: ``(F, C)`` float64 channel values, one row per frame.
    frames: np.ndarray
    frame_time_s: float
    source: str = "<memory>"

    @property
    def num_frames(self) -> int:
        return int(self.frames.shape[0])

    @property
    def duration_s(self) -> float:
        return self.num_frames * self.frame_time_s

    def joint_index(self, name: str) -> int:
        """Index of ``name`` (namespace prefix optional); :class:`BvhError` naming the file when absent."""
        name = strip_namespace(name)
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise BvhError(f"{self.source}: no joint named {name!r} (joints: {', '.join(self.joint_names)})") from None

    def local_rotations(self) -> np.ndarray:
        """``(F, J, 3, 3)`` local rotation matrices from the rotation channels, in each joint's channel order."""
        return np.ascontiguousarray(self._local_rotations_components().transpose(3, 2, 0, 1))

    def _local_rotations_components(self) -> np.ndarray:
        """:meth:`local_rotations` as ``(3, 3, J, F)`` (component-major: each matrix entry is one ``(J, F)``
        array, so composing rotations is a few whole-array multiply-adds instead of many tiny matrix products).
        Joints sharing a channel order (usually all of them) are composed as one batch."""
        frames, joints = self.num_frames, len(self.joint_names)
        rotations = np.zeros((3, 3, joints, frames))
        for i in range(3):
            rotations[i, i] = 1.0
        by_order: dict[str, tuple[list[int], list[list[int]]]] = {}
        for joint, names in enumerate(self.channels):
            start = int(self.channel_starts[joint])
            columns = [start + offset for offset, channel in enumerate(names) if channel.endswith("rotation")]
            if columns:
                order = "".join(channel[0] for channel in names if channel.endswith("rotation"))
                members, member_columns = by_order.setdefault(order, ([], []))
                members.append(joint)
                member_columns.append(columns)
        for order, (members, member_columns) in by_order.items():
            radians = np.deg2rad(self.frames.T[np.asarray(member_columns).T])  # (len(order), n, F)
            cosines, sines = np.cos(radians), np.sin(radians)
            composed = np.zeros((3, 3, len(members), frames))
            for i in range(3):
                composed[i, i] = 1.0
            for k, axis in enumerate(order):  # composed @ R_axis: only the two columns off the axis change
                i = "XYZ".index(axis)
                j, l = (i + 1) % 3, (i + 2) % 3
                column_j, column_l = composed[:, j].copy(), composed[:, l].copy()
                composed[:, j] = column_j * cosines[k] + column_l * sines[k]
                composed[:, l] = column_l * cosines[k] - column_j * sines[k]
            rotations[:, :, members] = composed
        return rotations

    def local_translations(self) -> np.ndarray:
        """``(F, J, 3)`` local translations: OFFSET with animated components replaced by position channels."""
        translations = np.empty((self.num_frames, *self.offsets.shape))
        translations[:] = self.offsets
        for joint, names in enumerate(self.channels):
            start = int(self.channel_starts[joint])
            for offset, channel in enumerate(names):
                if channel.endswith("position"):
                    translations[:, joint, "XYZ".index(channel[0])] = self.frames[:, start + offset]
        return translations

    def world_positions(self) -> np.ndarray:
        """``(F, J, 3)`` world joint positions by forward kinematics, vectorised over frames and over the joints of
        each tree depth (one batched product per depth level). Computed once per clip; each call returns a copy."""
        cached = self.__dict__.get("_world_positions")
        if cached is None:
            cached = self._forward_kinematics()
            cached.flags.writeable = False
            self.__dict__["_world_positions"] = cached  # a frozen dataclass: the cache bypasses __setattr__
        return cached.copy()

    def _forward_kinematics(self) -> np.ndarray:
        local_rotations = self._local_rotations_components()  # (3, 3, J, F)
        local_translations = np.ascontiguousarray(self.local_translations().transpose(2, 1, 0))  # (3, J, F)
        global_rotations = np.empty_like(local_rotations)
        positions = np.empty_like(local_translations)
        for level in _depth_levels(self.parents):
            parents = self.parents[level]
            if parents[0] < 0:  # the root level
                global_rotations[:, :, level] = local_rotations[:, :, level]
                positions[:, level] = local_translations[:, level]
                continue
            parent_rotations = global_rotations[:, :, parents]  # (3, 3, n, F)
            global_rotations[:, :, level] = (
                parent_rotations[:, :, None] * local_rotations[None, :, :, level]).sum(axis=1)
            positions[:, level] = positions[:, parents] + (
                parent_rotations * local_translations[None, :, level]).sum(axis=1)
        return np.ascontiguousarray(positions.transpose(2, 1, 0))

    def rest_positions(self) -> np.ndarray:
        """``(J, 3)`` joint positions of the rest pose (offsets only, no channel values)."""
        positions = np.zeros_like(self.offsets)
        for joint in range(len(self.joint_names)):
            parent = int(self.parents[joint])
            positions[joint] = self.offsets[joint] + (positions[parent] if parent >= 0 else 0.0)
        return positions


def _depth_levels(parents: np.ndarray) -> list[np.ndarray]:
    """Joint indices grouped by depth in the tree (root first); parents precede children in file order."""
    depth = np.zeros(len(parents), dtype=np.int64)
    for joint, parent in enumerate(parents):
        depth[joint] = depth[parent] + 1 if parent >= 0 else 0
    return [np.flatnonzero(depth == d) for d in range(int(depth.max()) + 1)] if len(parents) else []


class _Tokens:
    """Whitespace-separated tokens of the HIERARCHY part with their line numbers, for error messages."""

    def __init__(self, lines: list[str], source: str):
        self.items = [(token, number) for number, line in enumerate(lines, 1) for token in line.split()]
        self.position = 0
        self.source = source

    def peek(self) -> str | None:
        return self.items[self.position][0] if self.position < len(self.items) else None

    def line(self) -> int:
        if self.position < len(self.items):
            return self.items[self.position][1]
        return self.items[-1][1] if self.items else 0

    def next(self, what: str) -> str:
        if self.position >= len(self.items):
            raise BvhError(f"{self.source}: unexpected end of HIERARCHY, expected {what}")
        token = self.items[self.position][0]
        self.position += 1
        return token

    def expect(self, keyword: str) -> None:
        line = self.line()
        token = self.next(keyword)
        if token.upper() != keyword.upper():
            raise BvhError(f"{self.source}:{line}: expected {keyword!r}, found {token!r}")

    def number(self, what: str) -> float:
        line = self.line()
        token = self.next(what)
        try:
            value = float(token)
        except ValueError:
            raise BvhError(f"{self.source}:{line}: {what} must be a number, found {token!r}") from None
        if not math.isfinite(value):
            raise BvhError(f"{self.source}:{line}: {what} must be a finite number, found {token!r}")
        return value


def parse_bvh(text: str, source: str = "<memory>") -> BvhMotion:
    """Parse BVH ``text``; ``source`` names the file in error messages."""
    found = _MOTION.search(text)
    if found is None:
        raise BvhError(f"{source}: no MOTION section (is this a BVH file?)")
    lines = text[:found.start()].splitlines()  # the HIERARCHY part only: the frames are parsed in one block
    motion_line = len(lines)
    tokens = _Tokens(lines, source)
    tokens.expect("HIERARCHY")

    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []

    def parse_joint(parent: int, keyword: str, depth: int = 1) -> None:
        line = tokens.line()
        if depth > MAX_BVH_DEPTH:
            raise LimitError(f"{source}:{line}: the hierarchy is more than {MAX_BVH_DEPTH} joints deep (the limit on "
                             f"BVH nesting)")
        if len(names) >= MAX_BVH_JOINTS:
            raise LimitError(f"{source}:{line}: more than {MAX_BVH_JOINTS:,} joints (the limit on BVH joints)")
        if keyword == "End":
            tokens.expect("Site")
            if parent < 0:
                raise BvhError(f"{source}:{line}: End Site outside a joint")
            name = f"{names[parent]}_end"
        else:
            name = tokens.next("a joint name")
            if name == "{":
                raise BvhError(f"{source}:{line}: {keyword} without a name")
        index = len(names)
        names.append(name)
        parents.append(parent)
        tokens.expect("{")
        tokens.expect("OFFSET")
        offsets.append([tokens.number(f"OFFSET of {name}") for _ in range(3)])
        joint_channels: tuple[str, ...] = ()
        if keyword != "End" and (tokens.peek() or "").upper() == "CHANNELS":
            tokens.next("CHANNELS")
            count_line = tokens.line()
            count = tokens.number(f"CHANNELS count of {name}")
            if count != int(count) or not 0 <= count <= 6:
                raise BvhError(f"{source}:{count_line}: CHANNELS count of {name} must be 0..6, found {count:g}")
            read = []
            for _ in range(int(count)):
                channel_line = tokens.line()
                channel = tokens.next(f"a channel of {name}")
                if channel.lower() not in _CHANNEL_LOOKUP:
                    raise BvhError(
                        f"{source}:{channel_line}: unknown channel {channel!r} on joint {name} "
                        f"(expected one of {', '.join(_CHANNEL_NAMES)})"
                    )
                read.append(_CHANNEL_LOOKUP[channel.lower()])
            if len(set(read)) != len(read):
                raise BvhError(f"{source}:{count_line}: repeated channel on joint {name}: {' '.join(read)}")
            joint_channels = tuple(read)
        channels.append(joint_channels)
        while True:
            line = tokens.line()
            token = tokens.next(f"'}}' closing {name}")
            if token == "}":
                return
            if token.upper() == "JOINT" and keyword != "End":
                parse_joint(index, "JOINT", depth + 1)
            elif token == "End" and keyword != "End":
                parse_joint(index, "End", depth + 1)
            else:
                raise BvhError(f"{source}:{line}: unexpected {token!r} inside joint {name}")

    line = tokens.line()
    if tokens.next("ROOT").upper() != "ROOT":
        raise BvhError(f"{source}:{line}: expected ROOT after HIERARCHY")
    parse_joint(-1, "ROOT")
    if tokens.peek() is not None:
        raise BvhError(
            f"{source}:{tokens.line()}: more than one ROOT or text after the hierarchy ({tokens.peek()!r}); "
            "only one skeleton per file is supported"
        )

    frames, frame_time_s = _parse_motion(text[found.end():], motion_line, sum(len(c) for c in channels), source,
                                         len(names))
    raw_names = tuple(names)
    stripped = tuple(strip_namespace(name) for name in raw_names)
    if len(set(stripped)) != len(stripped):
        duplicates = sorted({name for name in stripped if stripped.count(name) > 1})
        raise BvhError(f"{source}: joint names repeated: {', '.join(duplicates)}")
    starts = np.cumsum([0] + [len(c) for c in channels[:-1]]).astype(np.int64)
    return BvhMotion(
        joint_names=stripped,
        raw_joint_names=raw_names,
        parents=np.asarray(parents, dtype=np.int64),
        offsets=np.asarray(offsets, dtype=np.float64),
        channels=tuple(channels),
        channel_starts=starts,
        frames=frames,
        frame_time_s=frame_time_s,
        source=source,
    )


_MOTION = re.compile(r"^[ \t]*MOTION[ \t]*\r?$\n?", re.IGNORECASE | re.MULTILINE)
_FRAMES = re.compile(r"^\s*frames\s*:\s*(\S+)\s*$", re.IGNORECASE)
_FRAME_TIME = re.compile(r"^\s*frame\s+time\s*:\s*(\S+)\s*$", re.IGNORECASE)


def _parse_motion(text: str, motion_line: int, num_channels: int, source: str, num_joints: int = 1
                  ) -> tuple[np.ndarray, float]:
    """The ``Frames:`` / ``Frame Time:`` header and the frame values after the MOTION line (``text`` starts after
    that line; ``motion_line`` is its 0-based line number, for messages). The values are read in one block by
    numpy's C text reader; only a file that fails it is read again line by line, to name the line at fault."""
    header: list[tuple[int, str]] = []  # (0-based line number, text) of the first two non-empty lines
    position, number = 0, motion_line + 1
    while len(header) < 2 and position < len(text):
        end = text.find("\n", position)
        end = len(text) if end < 0 else end
        line = text[position:end]
        if line.strip():
            header.append((number, line))
        position, number = end + 1, number + 1
    if len(header) < 2:
        raise BvhError(f"{source}:{motion_line + 1}: MOTION needs 'Frames:' and 'Frame Time:' lines")
    (frames_number, frames_line), (time_number, time_line) = header
    frames_match = _FRAMES.match(frames_line)
    time_match = _FRAME_TIME.match(time_line)
    if not frames_match:
        raise BvhError(f"{source}:{frames_number + 1}: expected 'Frames: N', found {frames_line.strip()!r}")
    if not time_match:
        raise BvhError(f"{source}:{time_number + 1}: expected 'Frame Time: SECONDS', found {time_line.strip()!r}")
    try:
        declared = int(frames_match.group(1))
        frame_time_s = float(time_match.group(1))
    except ValueError:
        raise BvhError(f"{source}:{frames_number + 1}: Frames must be an integer and Frame Time a number") from None
    if not (frame_time_s > 0 and math.isfinite(frame_time_s)):
        raise BvhError(f"{source}:{time_number + 1}: Frame Time must be positive and finite, found "
                       f"{time_match.group(1)!r}")
    if declared < 0:
        raise BvhError(f"{source}:{frames_number + 1}: Frames must not be negative, found {declared}")
    if declared * num_joints > MAX_BVH_JOINT_FRAMES:  # forward kinematics peaks at ~400 bytes per joint and frame
        raise LimitError(f"{source}:{frames_number + 1}: {num_joints:,} joints x {declared:,} frames = "
                         f"{num_joints * declared:,} is above the limit of {MAX_BVH_JOINT_FRAMES:,} joint-frames")
    data = text[position:]
    frames = None
    if data.strip():
        try:
            frames = np.loadtxt(io.StringIO(data), dtype=np.float64, ndmin=2, comments=None)
        except ValueError:
            frames = None  # ragged rows or a non-number: the line-by-line pass below names the line
        if frames is not None and frames.shape[1] != num_channels:
            frames = None
    if frames is None:
        frames = _parse_frame_lines(data, number, num_channels, source)
    if len(frames) != declared:
        raise BvhError(f"{source}: 'Frames: {declared}' but {len(frames)} frame lines follow")
    if declared == 0:
        raise BvhError(f"{source}: the clip has no frames")
    if not np.isfinite(frames).all():
        bad = int(np.argwhere(~np.isfinite(frames))[0, 0])
        raise BvhError(f"{source}: frame {bad} has a non-finite value")
    return frames, frame_time_s


def _parse_frame_lines(data: str, first_line: int, num_channels: int, source: str) -> np.ndarray:
    """The slow, exact reading of the frame lines (``first_line``: 0-based line number of ``data``'s first line),
    for files the block reader refuses: the error names the line and what is wrong with it."""
    rows = []
    for n, line in enumerate(data.splitlines(), first_line):
        values = line.split()
        if not values:
            continue
        if len(values) != num_channels:
            raise BvhError(
                f"{source}:{n + 1}: frame {len(rows)} has {len(values)} values, the hierarchy declares "
                f"{num_channels} channels"
            )
        rows.append(values)
    try:
        return np.asarray(rows, dtype=np.float64).reshape(len(rows), num_channels)
    except ValueError as error:
        raise BvhError(f"{source}: a frame value is not a number ({error})") from None


def load_bvh(path: str | os.PathLike) -> BvhMotion:
    """Read and parse a BVH file of at most :data:`~amateur_drawings.safety.limits.MAX_BVH_FILE_BYTES`
    (:class:`BvhError` for missing, unreadable, too large or malformed files)."""
    data = read_bounded_bytes(path, "BVH file", BvhError, MAX_BVH_FILE_BYTES)
    return parse_bvh(data.decode("utf-8", errors="replace"), source=str(path))


# --- Up axis and units ---------------------------------------------------------------------------------------------

UpAxis = Literal["+x", "-x", "+y", "-y", "+z", "-z"]
UP_AXES: tuple[str, ...] = ("+x", "-x", "+y", "-y", "+z", "-z")
#: File units a BVH may use, in metres per unit ("cmu": the CMU motion-capture BVHs' 1/0.45 inch, from their ASF
#: files' ``length 0.45``).
UNITS_M: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254, "cmu": 0.0254 / 0.45}
#: A standing adult's path length along the skeleton from an ankle up to the head joint (leg, pelvis, spine, neck),
#: about 1.5 m (Mixamo's 178 cm figure: 153 cm); the yardstick for guessing a file's units.
NOMINAL_FOOT_TO_HEAD_M = 1.5
#: Below these, the up-axis evidence is weak (a warning is logged): the fraction of frames whose head-over-feet
#: direction points most along the chosen axis, and the mean cosine between that direction and the axis.
MIN_UP_AGREEMENT = 0.8
MIN_UP_ALIGNMENT = 0.7


def up_axis_rotation(up_axis: str) -> np.ndarray:
    """The rotation taking the BVH's ``up_axis`` (e.g. "+z") to +Y, keeping the frame right-handed."""
    rotations = {
        "+y": np.eye(3),
        "-y": np.diag([1.0, -1.0, -1.0]),
        "+z": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
        "-z": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),
        "+x": np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]),
        "-x": np.array([[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]]),
    }
    key = str(up_axis).strip().lower()
    key = key if key[:1] in "+-" else "+" + key
    if key not in rotations:
        raise BvhError(f"up axis must be one of {', '.join(UP_AXES)}, got {up_axis!r}")
    return rotations[key]


def _normalised(name: str) -> str:
    return re.sub(r"[_\-\s.]", "", strip_namespace(name).lower())


def body_landmarks(motion: BvhMotion, head: str | None = None, feet: Sequence[str] | None = None
                   ) -> tuple[int | None, list[int]]:
    """Indices of the head joint and the foot joints, by the names given or else by common naming (``Head``,
    ``head``; ``LeftFoot``, ``RightAnkle``, ``lfoot`` ...; toes when no foot or ankle joint exists; the neck when no
    head joint does). ``(None, [])`` parts mean not found."""
    names = [_normalised(n) for n in motion.joint_names]
    if head is not None:
        head_index: int | None = motion.joint_index(head)
    else:
        head_index = next((i for i, n in enumerate(names) if n == "head"), None)
        if head_index is None:
            head_index = next((i for i, n in enumerate(names) if "head" in n and not n.endswith("end")), None)
        if head_index is None:
            head_index = next((i for i, n in enumerate(names) if "neck" in n), None)
    if feet is not None:
        return head_index, [motion.joint_index(f) for f in feet]
    for words in (("foot", "ankle"), ("toe",)):
        found = [i for i, n in enumerate(names) if any(n.endswith(w) or n.startswith(w) for w in words)
                 and not n.endswith("end")]
        if found:
            return head_index, found
    return head_index, []


@dataclass(frozen=True)
class UpAxisEstimate:
    """Which file axis points up, and how strongly the clip says so."""

    axis: str
    #: Fraction of frames whose head-over-feet direction points most along :attr:`axis` (1.0 for a standing clip).
    agreement: float
    #: Mean cosine between the per-frame head-over-feet direction and :attr:`axis` (about 0.95 standing upright).
    alignment: float
    weak: bool
    #: In words: what the estimate rests on (for logs and warnings).
    evidence: str


def detect_up_axis(motion: BvhMotion, head: str | None = None, feet: Sequence[str] | None = None,
                   positions: np.ndarray | None = None, warn: bool = True) -> UpAxisEstimate:
    """The up axis from the direction of gravity over the clip: after forward kinematics, the head is above the
    feet in (nearly) every frame of an upright actor, so the file axis that the head-over-feet direction follows
    across the frames is up. The rest pose is not used (Rokoko and some Mixamo exports have rest offsets along X
    and rotation channels that stand the figure up). Weak evidence (an actor lying, rolling or doing handstands
    for much of the clip, or no head and foot joints to look at) logs a warning naming the file and how to set the
    axis (``up:`` in a motion config)."""
    head_index, feet_indices = body_landmarks(motion, head, feet)
    if head_index is None or not feet_indices:
        axis = _rest_pose_up(motion)
        estimate = UpAxisEstimate(axis, 0.0, 0.0, True,
                                  f"no head and foot joints to follow (joints: {', '.join(motion.joint_names)}); "
                                  f"guessed {axis} from the rest pose's extent")
    else:
        world = motion.world_positions() if positions is None else np.asarray(positions, dtype=np.float64)
        direction = world[:, head_index] - world[:, feet_indices].mean(axis=1)
        length = np.linalg.norm(direction, axis=1)
        moving = length > 1e-9 * max(float(length.max()), 1e-300)
        unit = direction[moving] / length[moving, None]
        if len(unit) == 0:
            axis = _rest_pose_up(motion)
            estimate = UpAxisEstimate(axis, 0.0, 0.0, True, f"the head and feet coincide; guessed {axis} from the "
                                      "rest pose's extent")
        else:
            mean = unit.mean(axis=0)
            component = int(np.argmax(np.abs(mean)))
            sign = 1.0 if mean[component] >= 0 else -1.0
            axis = ("+" if sign > 0 else "-") + "xyz"[component]
            agreement = float(np.mean((np.argmax(np.abs(unit), axis=1) == component) & (unit[:, component] * sign > 0)))
            alignment = float(np.mean(unit[:, component] * sign))
            weak = agreement < MIN_UP_AGREEMENT or alignment < MIN_UP_ALIGNMENT
            estimate = UpAxisEstimate(
                axis, agreement, alignment, weak,
                f"{motion.joint_names[head_index]} above {', '.join(motion.joint_names[i] for i in feet_indices)} "
                f"along {axis} in {agreement:.0%} of {len(unit)} frames (mean cosine {alignment:.2f})")
    if warn and estimate.weak:
        logger.warning("%s: up axis %s guessed from weak evidence: %s; if the figure is not upright, set the axis "
                       "(`up: +y` or `+z` in a motion config)", motion.source, estimate.axis, estimate.evidence)
    return estimate


def _rest_pose_up(motion: BvhMotion) -> str:
    """Last resort: the axis of the rest pose's largest extent, signed towards the side away from the root."""
    rest = motion.rest_positions()
    extent = np.ptp(rest, axis=0)
    component = int(np.argmax(extent))
    far = rest[np.argmax(np.abs(rest[:, component] - rest[0, component])), component] - rest[0, component]
    return ("+" if far >= 0 else "-") + "xyz"[component]


@dataclass(frozen=True)
class UnitsEstimate:
    """The file's length unit, guessed from the skeleton's size."""

    name: str
    metres_per_unit: float
    #: The skeleton's ankle-to-head path length (rest offsets), in file units; 0 when no landmarks were found.
    foot_to_head: float
    weak: bool
    evidence: str


def detect_units(motion: BvhMotion, head: str | None = None, feet: Sequence[str] | None = None,
                 warn: bool = True) -> UnitsEstimate:
    """The unit (m, cm, mm or inches) that makes the skeleton's ankle-to-head path length (summed bone lengths,
    so independent of pose and axes) closest to a standing adult's (:data:`NOMINAL_FOOT_TO_HEAD_M`) on a log scale.
    Weak (a warning) when even the best unit leaves it more than 2x off, or no head and foot joints exist."""
    head_index, feet_indices = body_landmarks(motion, head, feet)
    lengths = np.linalg.norm(motion.offsets, axis=1)
    if head_index is None or not feet_indices:
        length = float(np.ptp(motion.rest_positions(), axis=0).max())
        basis = "the rest pose's largest extent (no head and foot joints)"
    else:
        length = float(np.mean([_path_length(motion.parents, lengths, foot, head_index) for foot in feet_indices]))
        basis = f"the ankle-to-head path ({motion.joint_names[head_index]})"
    if not length > 0:
        estimate = UnitsEstimate("m", 1.0, 0.0, True, "the skeleton has no size; taken as metres")
    else:
        errors = {name: abs(np.log(length * factor / NOMINAL_FOOT_TO_HEAD_M)) for name, factor in UNITS_M.items()}
        name = min(errors, key=errors.get)
        weak = bool(errors[name] > np.log(2.0) or head_index is None or not feet_indices)
        estimate = UnitsEstimate(name, UNITS_M[name], length, weak,
                                 f"{basis} is {length:.4g} file units: {length * UNITS_M[name]:.2f} m in {name}")
    if warn and estimate.weak:
        logger.warning("%s: units guessed as %s from weak evidence: %s; set `scale` in a motion config to override",
                       motion.source, estimate.name, estimate.evidence)
    return estimate


def _path_length(parents: np.ndarray, lengths: np.ndarray, first: int, second: int) -> float:
    """Summed bone lengths along the tree path between joints ``first`` and ``second``."""
    def ancestry(joint: int) -> list[int]:
        chain = []
        while joint >= 0:
            chain.append(joint)
            joint = int(parents[joint])
        return chain

    up, down = ancestry(first), ancestry(second)
    common = next(j for j in up if j in set(down))
    return float(sum(lengths[j] for j in up[:up.index(common)]) + sum(lengths[j] for j in down[:down.index(common)]))
