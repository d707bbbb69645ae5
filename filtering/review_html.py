"""Self-contained, keyboard-driven HTML review pages, and the import of what reviewers export from them.

Two pages, both built by the toolkit's one review-page builder (:mod:`amateur_drawings.review`):

- the **cluster gallery** (paper: 68 of 100 clusters discarded by eye): one card per cluster with its size and
  the members nearest, around the median and farthest from the centroid; ``k`` keep, ``d`` discard, ``m`` mixed
  (its members are then shown one by one on the image page);
- the **image page** (``cluster/images.html``): one card per image whose out-of-domain score
  (:mod:`filtering.ood`) contradicts its cluster's decision, or whose cluster was marked mixed, with the score
  and the cluster's decision on the card; ``k`` keep, ``d`` discard (overrides the cluster's decision);
- the **manual review** batches: one card per image; keys ``1``-``7`` toggle the paper's seven exclusion
  reasons (:data:`REASONS`), ``a`` accepts, ``t`` writes a free-text note.

Both: arrows (or ``n``/``p``) move, ``u`` clears, ``e`` exports. Thumbnails are embedded (``data:`` URIs), so a
page is one file that can be mailed to a reviewer; marks survive a reload (``localStorage``). The export is a
JSON file (downloaded, and shown in the page) that names the clustering or review run it belongs to;
:func:`import_cluster_decisions` and :func:`import_review_decisions` refuse a file made for another run, then
append its decisions to a JSON-lines log that only grows.
"""

from __future__ import annotations

import html
import os
from pathlib import Path
from collections.abc import Iterable
from typing import Sequence

from amateur_drawings.util.fileio import atomic_write_text  # noqa: F401  (re-exported for callers of this module)
from amateur_drawings.review import (Card, Choice, DecisionError, PageSpec, choice_checker, import_decisions,
                                     read_decision_log, thumbnail_data_uri, write_review_page)

__all__ = ["CLUSTER_DECISIONS", "REASONS", "REASON_NAMES", "DecisionError", "import_cluster_decisions",
           "import_image_decisions", "import_review_decisions", "read_decision_log", "thumbnail_data_uri",
           "write_cluster_gallery", "write_image_page", "write_review_batch"]

CLUSTER_DECISIONS = ("keep", "discard", "mixed")

#: The paper's seven reasons for exclusion in manual review, with the share of exclusions it reports.
REASONS: tuple[tuple[str, str, float], ...] = (
    ("not_freehand", "Not freehand (traced, printed, digital)", 0.30),
    ("no_full_figure", "No full-bodied human figure", 0.24),
    ("personal_information", "Personal information visible", 0.20),
    ("protected_ip", "Protected intellectual property", 0.15),
    ("wrong_orientation", "Wrong orientation", 0.04),
    ("out_of_domain", "Out of domain", 0.04),
    ("vulgar", "Vulgar", 0.03),
)
REASON_NAMES = tuple(name for name, _, _ in REASONS)


def _cluster_spec(clustering_id: str) -> PageSpec:
    return PageSpec(kind="cluster", run_id=clustering_id, key_name="cluster",
                    decisions=(Choice("k", "keep"), Choice("d", "discard"), Choice("m", "mixed")))


def _image_spec(page_id: str) -> PageSpec:
    return PageSpec(kind="image", run_id=page_id, key_name="row",
                    decisions=(Choice("k", "keep"), Choice("d", "discard")))


def _review_spec(review_id: str, batch: int = 0) -> PageSpec:
    return PageSpec(kind="review", run_id=review_id, key_name="index", batch=int(batch),
                    decisions=(Choice("a", "keep", "accept"),),
                    reasons=tuple(Choice(str(number + 1), name, label)
                                  for number, (name, label, _) in enumerate(REASONS)),
                    reason_decision="exclude", note=True)


def write_cluster_gallery(path: str | os.PathLike, clustering_id: str, clusters: Iterable[dict]) -> Path:
    """The cluster keep/discard page. ``clusters``: dicts with ``cluster``, ``size``, ``mean_distance`` and
    ``groups``: ``{"nearest" | "median" | "farthest": [(caption, data_uri), ...]}`` (a generator: the page is
    written card by card, memory holds one cluster's thumbnails)."""
    def card(cluster: dict) -> Card:
        groups = "".join(
            f'<div class="group">{name}</div>' + "".join(
                f'<img src="{uri}" title="{html.escape(caption)}" alt="{html.escape(caption)}">'
                for caption, uri in cluster["groups"].get(name, []))
            for name in ("nearest", "median", "farthest") if cluster["groups"].get(name))
        return Card(int(cluster["cluster"]), f'cluster {int(cluster["cluster"])} \u00b7 {int(cluster["size"])} '
                    f'images \u00b7 mean distance {cluster["mean_distance"]:.3f}', groups)

    cards = (card(cluster) for cluster in clusters)
    return write_review_page(path, f"Clusters of {clustering_id}", _cluster_spec(clustering_id), cards)


#: What becomes of the images to decide that the page's budget left out, by section of the page.
NOT_SHOWN_FATE = {"rescue_candidates": "likely drawings of discarded clusters, which stay discarded",
                  "mixed": "members of mixed clusters, which stay kept",
                  "stray_candidates": "likely strays of kept clusters, which stay kept"}


def budget_html(budget: dict) -> str:
    """The page's budget and what it left unshown (``budget``: ``shown``, ``candidates``, ``max_count``,
    ``max_fraction``, ``min_count`` (optional), ``num_rows`` and ``not_shown``, a count per section of
    :data:`NOT_SHOWN_FATE`)."""
    left = budget["candidates"] - budget["shown"]
    floor = budget.get("min_count", 0)
    why = (f"at least {floor} (image_review.min_count)" if budget["max_count"] == floor and floor else
           f"{budget['max_fraction']:.0%} of the {budget['num_rows']} uploads (image_review.max_fraction)")
    text = (f"This page shows {budget['shown']} of the {budget['candidates']} images to decide one by one: its "
            f"budget is {budget['max_count']} images, {why}.")
    if left:
        parts = [f"{count} {NOT_SHOWN_FATE[name]}" for name, count in budget["not_shown"].items() if count]
        text += (f" Not shown: {left} ({'; '.join(parts)}). Raise image_review.max_fraction and run again to see "
                 f"them.")
    return f'<p id="budget" class="{"over" if left else "within"}">{html.escape(text)}</p>'


def write_image_page(path: str | os.PathLike, page_id: str, items: Sequence[dict], budget: dict | None = None) -> Path:
    """The per-image keep/discard page. ``items``: dicts with ``row``, ``caption`` (the cluster, its decision and
    the image's in-domain score) and ``uri``; ``budget``: see :func:`budget_html` (shown above the cards)."""
    cards = [Card(int(item["row"]), item["caption"],
                  f'<img src="{item["uri"]}" alt="{html.escape(item["caption"])}">') for item in items]
    intro = (budget_html(budget) if budget else "") + (
             "<p>Images whose in-domain score disagrees with their cluster's decision, and the members of clusters "
             "marked mixed (or, when mixed clusters are re-clustered, a few members of each of their sub-clusters, "
             "side by side). k keeps an image, d discards it; this overrides its cluster's decision. The members of "
             "a sub-cluster that are not shown follow the decisions on its shown ones when those agree, and their "
             "own in-domain score when they do not.</p>")
    return write_review_page(path, f"Images to decide one by one ({page_id})", _image_spec(page_id), cards,
                             intro_html=intro)


def import_image_decisions(export_path: str | os.PathLike, page_id: str, valid_rows: set[int],
                           log_path: str | os.PathLike) -> int:
    """Check an exported image page against ``page_id`` and append its decisions to ``log_path``."""
    check = choice_checker("row", valid_rows, ("keep", "discard"), f"an image of page {page_id}")
    return import_decisions(export_path, kind="image", run_id=page_id, what="image page", id_field="page_id",
                            key_name="row", check=check, log_path=log_path)


def write_review_batch(path: str | os.PathLike, review_id: str, batch: int, items: Sequence[dict]) -> Path:
    """One manual-review page. ``items``: dicts with ``index`` (embedding row), ``caption`` and ``uri``."""
    cards = [Card(int(item["index"]), item["caption"],
                  f'<img src="{item["uri"]}" alt="{html.escape(item["caption"])}">') for item in items]
    return write_review_page(path, f"Review {review_id} batch {batch}", _review_spec(review_id, batch), cards)


def import_cluster_decisions(export_path: str | os.PathLike, clustering: dict, log_path: str | os.PathLike) -> int:
    """Check an exported cluster gallery file against ``clustering`` and append its decisions to ``log_path``;
    returns how many were appended (0 when this file was imported before)."""
    clustering_id = clustering["clustering_id"]
    num_clusters = clustering["num_clusters"]
    check = choice_checker("cluster", range(num_clusters), CLUSTER_DECISIONS,
                           f"a cluster of {clustering_id} (0..{num_clusters - 1})")
    return import_decisions(export_path, kind="cluster", run_id=clustering_id, what="clustering",
                            id_field="clustering_id", key_name="cluster", check=check, log_path=log_path)


def import_review_decisions(export_path: str | os.PathLike, review_id: str, valid_indices: set[int],
                            log_path: str | os.PathLike) -> int:
    """Check an exported review batch against ``review_id`` and append its decisions to ``log_path``."""
    check = choice_checker("index", valid_indices, ("keep", "exclude"), f"an image of review {review_id}",
                           reasons=REASON_NAMES, needs_reason="exclude")
    return import_decisions(export_path, kind="review", run_id=review_id, what="review run", id_field="review_id",
                            key_name="index", check=check, log_path=log_path)
