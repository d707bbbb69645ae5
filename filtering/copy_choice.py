"""Which copy of a near-duplicate group is kept: groups led by their best copy (:func:`leader_groups`), and each
group's kept copy chosen by its quality and its terms against the rest of the group (:func:`best_copies`:
coverage, orientation, agreement). The groups come from :mod:`filtering.dedup`'s verified candidate pairs.
"""

from __future__ import annotations

import numpy as np


#: Weight of the coverage term in :func:`best_copies` (mean log area scale of a copy's key points into the other
#: copies': the uncropped original shows the most of the sheet), chosen with
#: :data:`filtering.signals.QUALITY_WEIGHTS`.
COVERAGE_WEIGHT = 0.5
#: Weight of the orientation term in :func:`best_copies`: the share of the other members whose key points a copy's
#: map onto turned by less than 45 degrees (that face its way). Most uploads of a drawing are upright, so the copies
#: that face the way most of the group faces are the upright ones, and a copy saved sideways or upside down faces
#: alone; among the upright ones, resolution, sharpness, detail and coverage decide as before.
ORIENTATION_WEIGHT = 1.0


#: Weight of the agreement term in :func:`best_copies`: a copy's mean number of verified ORB matches into the other
#: members, over the most any eligible member of its group has. Every re-upload is one change away from the
#: original (a turn, a crop, a second photo, an edit) and two changes away from another re-upload, so the original
#: agrees best with the rest of its group; an edited copy (extra strokes: sharper), a crop (no plain border:
#: sharper) or a screen photo agree less. 2: on the calibration stream (seed 0) the share of true groups whose
#: best-scored member is the original is 0.910 without it and 0.917 at 0.5-2 (0.925 at 3); see
#: docs/results/curation.md.
AGREEMENT_WEIGHT = 2.0


def copy_group_terms(signals: dict[str, np.ndarray], member: int, others: list[int],
                     pair_matches: dict[tuple[int, int], float] | None = None) -> dict[str, float]:
    """The terms of ``member`` as the kept copy of a group (``others``: the group's other members), from the ORB
    homography of its key points into each other member's (:func:`filtering.signals.verified_homography`):
    ``coverage``, the mean log area scale (pairs without a plausible homography count 0); ``orientation``, the share
    of the others it maps onto turned by less than 45 degrees; ``matches``, its mean number of verified matches
    with them, counted from the lower row to the higher as the rule counts them, so that a pair counts the same for
    both its members (``pair_matches``: those counts where known, keyed by ``(lower, higher)``; the agreement term
    of :func:`best_copies` is this mean over the group's largest)."""
    from filtering.signals import verified_homography

    scales, facing, matches = [], 0, []
    for other in others:
        count, homography = verified_homography(signals, member, other)
        key = (min(member, other), max(member, other))
        if pair_matches is not None and key in pair_matches:
            count = pair_matches[key]
        elif member > other:
            count = verified_homography(signals, other, member)[0]
        matches.append(count)
        if homography is not None:
            scales.append(float(np.log(max(abs(np.linalg.det(homography[:2, :2])), 1e-6))))
            facing += abs(float(np.degrees(np.arctan2(homography[1, 0], homography[0, 0])))) < 45
    return {"coverage": float(np.mean(scales)) if scales else 0.0, "orientation": facing / max(1, len(others)),
            "matches": float(np.mean(matches)) if matches else 0.0}


def copy_score(quality: float, terms: dict[str, float], most_matches: float, coverage_weight: float = COVERAGE_WEIGHT,
               orientation_weight: float = ORIENTATION_WEIGHT, agreement_weight: float = AGREEMENT_WEIGHT) -> float:
    """A member's score as the kept copy: ``quality`` (:func:`filtering.signals.copy_quality`) plus the weighted
    :func:`copy_group_terms` (``most_matches``: the largest ``matches`` among the candidates)."""
    agreement = terms["matches"] / most_matches if most_matches > 0 else 0.0
    return float(quality + coverage_weight * terms["coverage"] + orientation_weight * terms["orientation"]
                 + agreement_weight * agreement)


def best_copies(groups: list[tuple[int, np.ndarray]], pairs: np.ndarray, signals: dict[str, np.ndarray],
                coverage_weight: float = COVERAGE_WEIGHT, orientation_weight: float = ORIENTATION_WEIGHT,
                agreement_weight: float = AGREEMENT_WEIGHT) -> list[tuple[int, np.ndarray]]:
    """The kept copy of each :func:`leader_groups` group chosen again among the members that are duplicates of
    *every* other member (so a member stays a duplicate of its kept copy): the highest :func:`copy_score`, that is
    ``signals["quality"]`` (:func:`filtering.signals.copy_quality`) plus ``coverage_weight`` times its coverage (a
    cropped copy maps into the original shrunk, the original into a crop enlarged), plus ``orientation_weight``
    times the share of the other members it faces (:data:`ORIENTATION_WEIGHT`: the copy facing the way most of
    its group faces), plus ``agreement_weight`` times its verified matches into the others relative to the best
    eligible member's (:data:`AGREEMENT_WEIGHT`: the original is one change away from every copy). ``pairs``:
    ``(i, j)`` rows, or ``(i, j, verified matches)`` as :func:`filtering.signals.verified_matches` counted them."""
    pairs = np.asarray(pairs, np.float64).reshape(len(pairs), -1)
    paired = {(int(i), int(j)) for i, j in pairs[:, :2]}
    paired |= {(j, i) for i, j in paired}
    pair_matches = {(min(int(i), int(j)), max(int(i), int(j))): float(m) for i, j, m in pairs[:, :3]} \
        if pairs.shape[1] >= 3 else None
    chosen = []
    for leader, members in groups:
        others = [int(m) for m in members]
        eligible = [m for m in others if all(o == m or (m, o) in paired for o in others)]
        terms = {m: copy_group_terms(signals, m, [o for o in others if o != m], pair_matches) for m in sorted(eligible)}
        most = max((t["matches"] for t in terms.values()), default=0.0)
        best, best_score = leader, None
        for member, member_terms in terms.items():
            score = copy_score(float(signals["quality"][member]), member_terms, most, coverage_weight,
                               orientation_weight, agreement_weight)
            if best_score is None or score > best_score:
                best, best_score = member, score
        chosen.append((best, members))
    return chosen


def leader_groups(pairs: np.ndarray, quality: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """Duplicate groups that cannot chain: rows in order of ``quality`` (best first, ties to the lower row); each
    row not yet grouped leads a group of the ungrouped rows paired with it directly. A member is always a
    duplicate of its group's kept row (the leader, the best of the group), never only of another member.
    Returns ``(kept, members)`` for every group with two or more members, members sorted, largest first."""
    partners: dict[int, set[int]] = {}
    for i, j in np.asarray(pairs, np.int64)[:, :2]:
        partners.setdefault(int(i), set()).add(int(j))
        partners.setdefault(int(j), set()).add(int(i))
    order = sorted(partners, key=lambda r: (-float(quality[r]), r))
    grouped: set[int] = set()
    groups = []
    for leader in order:
        if leader in grouped:
            continue
        members = sorted({leader} | {p for p in partners[leader] if p not in grouped})
        grouped.update(members)
        if len(members) > 1:
            groups.append((leader, np.array(members, np.int64)))
    return sorted(groups, key=lambda g: (-len(g[1]), int(g[1][0])))
