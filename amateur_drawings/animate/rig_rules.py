"""How each bone's 2D orientation from the clip poses the character's rig: the two rule sets (:data:`RigRules`).

:func:`~amateur_drawings.animate.retarget.retarget` measures, per frame, each mapped bone's turn from the drawing
(its BVH segment's orientation on its group's plane, less the drawn bone's angle) and the root's path; a rule set
turns those into joint positions:

* ``"drawn"`` (:func:`drawn_rig`, this project's): a mapped bone takes exactly its segment's orientation, plus,
  where several bones share one segment (six arms on two), its drawn angle from their mean (:func:`fan_offsets`);
  an unmapped bone turns with its parent joint, which turns with its first mapped child bone; a profile drawing
  moves the way it faces (:func:`facing_of`).
* ``"reference"`` (:func:`reference_rig`): AnimatedDrawings' rig (``AnimatedDrawingRig._set_global_orientations``)
  step for step.

The rules' root motion differs too (the lateral path on a frontal plane), which ``retarget`` applies.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from amateur_drawings.animate.rig import Skeleton

#: How BVH orientations pose the rig and move its root: "reference", AnimatedDrawings' rules step for step; "drawn",
#: this project's (shared limbs keep the drawing's fan, a mapped bone takes exactly its BVH orientation, lateral root
#: motion along the actor's own lateral axis, profile drawings move the way they face).
RigRules = Literal["reference", "drawn"]
RIG_RULES = ("reference", "drawn")


def drawn_rig(skeleton: Skeleton, turn: np.ndarray, mapped: np.ndarray, root: np.ndarray) -> np.ndarray:
    """``(F, J, 2)`` joint positions by this project's rule, from each bone's turn from the drawing ``(F, J)``
    (mapped bones only; shared segments already fanned by :func:`fan_offsets`) and the root's path ``(F, 2)``: a
    mapped bone turns by its own turn; an unmapped one by its parent joint's, and a joint turns with its first
    mapped child bone, else with its parent joint."""
    parents = skeleton.parents
    num_frames, count = turn.shape
    joint_turn = np.zeros((num_frames, count))
    for joint in range(count):
        children = [c for c in range(count) if int(parents[c]) == joint and mapped[c]]
        parent = int(parents[joint])
        if children:
            joint_turn[:, joint] = turn[:, children[0]]
        elif parent >= 0:
            joint_turn[:, joint] = joint_turn[:, parent]
    out = np.zeros((num_frames, count, 2))
    for child in range(count):
        parent = int(parents[child])
        if parent < 0:
            out[:, child] = root
            continue
        vector = skeleton.positions[child] - skeleton.positions[parent]
        bone_turn = turn[:, child] if mapped[child] else joint_turn[:, parent]
        cos, sin = np.cos(bone_turn), np.sin(bone_turn)
        out[:, child] = out[:, parent] + np.stack([cos * vector[0] - sin * vector[1],
                                                   sin * vector[0] + cos * vector[1]], axis=1)
    return out


def facing_of(skeleton: Skeleton) -> Literal["left", "right"]:
    """Which way a drawing faces: a head well to one side of the chest is a profile facing that way; frontal
    drawings, and skeletons without the human neck, torso and shoulders, move right, as in the paper."""
    if not {"left_shoulder", "right_shoulder", "neck", "torso"} <= set(skeleton.names):
        return "right"
    shoulders = abs(skeleton.position("left_shoulder")[0] - skeleton.position("right_shoulder")[0])
    offset = skeleton.position("neck")[0] - skeleton.position("torso")[0]
    scale = max(shoulders, 0.25 * float(np.linalg.norm(skeleton.position("neck") - skeleton.position("torso"))), 1e-6)
    return "left" if offset < -0.5 * scale else "right"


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


def reference_rig(skeleton: Skeleton, turn: np.ndarray, mapped: np.ndarray, root: np.ndarray) -> np.ndarray:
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
