"""BVH motion files: a tolerant parser and vectorised forward kinematics.

Real-world BVH files differ in ways this parser accepts: any channel order per joint, position channels on any
joint (not only the root), tabs and repeated spaces, ``Frame Time`` with or without a space before the colon, and
namespaced joint names such as ``mixamorig:Hips`` (the prefix is dropped from :attr:`BvhMotion.joint_names`, kept in
:attr:`BvhMotion.raw_joint_names`). End Sites become joints named ``<parent>_end`` with no channels.

Conventions: rotations are in degrees; a joint whose channels read ``Zrotation Xrotation Yrotation`` has local
rotation ``Rz @ Rx @ Ry`` (column vectors, as the format specifies). Position channels replace the matching
component of the joint's OFFSET (the usual reading: the root's OFFSET is normally zero, and exporters that animate
other joints' translation write the full local translation).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from amateur_drawings.animate.errors import BvhError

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
        frames, joints = self.num_frames, len(self.joint_names)
        rotations = np.broadcast_to(np.eye(3), (frames, joints, 3, 3)).copy()
        for joint, names in enumerate(self.channels):
            start = int(self.channel_starts[joint])
            for offset, channel in enumerate(names):
                if channel.endswith("rotation"):
                    axis_rotation = _axis_rotations(channel[0], self.frames[:, start + offset])
                    rotations[:, joint] = rotations[:, joint] @ axis_rotation
        return rotations

    def local_translations(self) -> np.ndarray:
        """``(F, J, 3)`` local translations: OFFSET with animated components replaced by position channels."""
        translations = np.broadcast_to(self.offsets, (self.num_frames, *self.offsets.shape)).copy()
        for joint, names in enumerate(self.channels):
            start = int(self.channel_starts[joint])
            for offset, channel in enumerate(names):
                if channel.endswith("position"):
                    translations[:, joint, "XYZ".index(channel[0])] = self.frames[:, start + offset]
        return translations

    def world_positions(self) -> np.ndarray:
        """``(F, J, 3)`` world joint positions by forward kinematics (vectorised over frames)."""
        local_rotations = self.local_rotations()
        local_translations = self.local_translations()
        frames, joints = self.num_frames, len(self.joint_names)
        global_rotations = np.empty((frames, joints, 3, 3))
        positions = np.empty((frames, joints, 3))
        for joint in range(joints):
            parent = int(self.parents[joint])
            if parent < 0:
                global_rotations[:, joint] = local_rotations[:, joint]
                positions[:, joint] = local_translations[:, joint]
            else:
                parent_rotation = global_rotations[:, parent]
                global_rotations[:, joint] = parent_rotation @ local_rotations[:, joint]
                positions[:, joint] = positions[:, parent] + np.einsum(
                    "fij,fj->fi", parent_rotation, local_translations[:, joint]
                )
        return positions

    def rest_positions(self) -> np.ndarray:
        """``(J, 3)`` joint positions of the rest pose (offsets only, no channel values)."""
        positions = np.zeros_like(self.offsets)
        for joint in range(len(self.joint_names)):
            parent = int(self.parents[joint])
            positions[joint] = self.offsets[joint] + (positions[parent] if parent >= 0 else 0.0)
        return positions


def _axis_rotations(axis: str, angles_deg: np.ndarray) -> np.ndarray:
    """``(F, 3, 3)`` rotations about the ``axis`` ('X', 'Y' or 'Z') by ``angles_deg``."""
    radians = np.deg2rad(angles_deg)
    cos, sin = np.cos(radians), np.sin(radians)
    out = np.zeros((len(radians), 3, 3))
    i = "XYZ".index(axis)
    j, k = (i + 1) % 3, (i + 2) % 3
    out[:, i, i] = 1.0
    out[:, j, j] = cos
    out[:, k, k] = cos
    out[:, j, k] = -sin
    out[:, k, j] = sin
    return out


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
            return float(token)
        except ValueError:
            raise BvhError(f"{self.source}:{line}: {what} must be a number, found {token!r}") from None


def parse_bvh(text: str, source: str = "<memory>") -> BvhMotion:
    """Parse BVH ``text``; ``source`` names the file in error messages."""
    lines = text.splitlines()
    motion_line = next((n for n, line in enumerate(lines) if line.strip().upper() == "MOTION"), None)
    if motion_line is None:
        raise BvhError(f"{source}: no MOTION section (is this a BVH file?)")
    tokens = _Tokens(lines[:motion_line], source)
    tokens.expect("HIERARCHY")

    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []

    def parse_joint(parent: int, keyword: str) -> None:
        line = tokens.line()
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
                parse_joint(index, "JOINT")
            elif token == "End" and keyword != "End":
                parse_joint(index, "End")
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

    frames, frame_time_s = _parse_motion(lines, motion_line, sum(len(c) for c in channels), source)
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


_FRAMES = re.compile(r"^\s*frames\s*:\s*(\S+)\s*$", re.IGNORECASE)
_FRAME_TIME = re.compile(r"^\s*frame\s+time\s*:\s*(\S+)\s*$", re.IGNORECASE)


def _parse_motion(lines: list[str], motion_line: int, num_channels: int, source: str) -> tuple[np.ndarray, float]:
    header = [n for n in range(motion_line + 1, len(lines)) if lines[n].strip()]
    if len(header) < 2:
        raise BvhError(f"{source}:{motion_line + 1}: MOTION needs 'Frames:' and 'Frame Time:' lines")
    frames_match = _FRAMES.match(lines[header[0]])
    time_match = _FRAME_TIME.match(lines[header[1]])
    if not frames_match:
        raise BvhError(f"{source}:{header[0] + 1}: expected 'Frames: N', found {lines[header[0]].strip()!r}")
    if not time_match:
        raise BvhError(f"{source}:{header[1] + 1}: expected 'Frame Time: SECONDS', found {lines[header[1]].strip()!r}")
    try:
        declared = int(frames_match.group(1))
        frame_time_s = float(time_match.group(1))
    except ValueError:
        raise BvhError(f"{source}:{header[0] + 1}: Frames must be an integer and Frame Time a number") from None
    if not frame_time_s > 0:
        raise BvhError(f"{source}:{header[1] + 1}: Frame Time must be positive, found {frame_time_s}")
    data_lines = [n for n in header[2:]]
    rows = []
    for n in data_lines:
        values = lines[n].split()
        if len(values) != num_channels:
            raise BvhError(
                f"{source}:{n + 1}: frame {len(rows)} has {len(values)} values, the hierarchy declares "
                f"{num_channels} channels"
            )
        rows.append(values)
    if len(rows) != declared:
        raise BvhError(f"{source}: 'Frames: {declared}' but {len(rows)} frame lines follow")
    if declared == 0:
        raise BvhError(f"{source}: the clip has no frames")
    try:
        frames = np.asarray(rows, dtype=np.float64).reshape(declared, num_channels)
    except ValueError as error:
        raise BvhError(f"{source}: a frame value is not a number ({error})") from None
    if not np.isfinite(frames).all():
        bad = int(np.argwhere(~np.isfinite(frames))[0, 0])
        raise BvhError(f"{source}: frame {bad} has a non-finite value")
    return frames, frame_time_s


def load_bvh(path: str | os.PathLike) -> BvhMotion:
    """Read and parse a BVH file (:class:`BvhError` for missing, unreadable or malformed files)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as error:
        raise BvhError(f"{path}: cannot read BVH file: {error.strerror or error}") from None
    return parse_bvh(text, source=str(path))
