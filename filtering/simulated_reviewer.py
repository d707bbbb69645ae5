"""The simulated reviewer, for scoring the method on a synthetic upload stream only: it reads the stream's truth
for exactly the images a page shows, as a person looking at those thumbnails would see them
(``cluster_review.source: simulated``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from amateur_drawings.util.fileio import atomic_write_json
from amateur_drawings.synth.uploads import load_truth
from filtering import cluster as clustering
from filtering.config import FilterRunConfig
from filtering.extract import load_embeddings
from filtering.layout import Paths


def simulated_cluster_decisions(config: FilterRunConfig, out_path: Path) -> Path:
    """A simulated reviewer, for scoring the method on a synthetic stream only.

    What it uses, exactly: for each cluster, the members the gallery shows (``cluster.gallery``: the ``nearest``
    to the centroid, ``median`` around the median distance and the ``farthest``; the same
    :func:`filtering.cluster.gallery_members` call that builds ``gallery.html``) and, for those members only, the
    truth file's ``in_domain`` label, as a human looking at those thumbnails would see it. It discards the
    cluster when more than half of the shown members are out of domain, and keeps it otherwise. It never looks at
    the labels of members the gallery does not show, nor at the cluster's true composition; the cluster size and
    mean distance (also on the card) are not used. When the minority among the shown members (drawings or not) is
    at least ``cluster_review.simulated_mixed_share``, it marks the cluster ``mixed`` instead."""
    paths = Paths(config.work_dir)
    truth = load_truth(config.input.truth_file)
    _, manifest = load_embeddings(paths.features)
    record = clustering.load_clustering(paths.cluster)
    arrays = clustering.load_cluster_arrays(paths.cluster)
    gallery = config.cluster.gallery
    decisions = []
    by_cluster = clustering.members_by_cluster(arrays["assignments"], record["num_clusters"])
    for cluster in range(record["num_clusters"]):
        members = clustering.gallery_members(arrays["assignments"], arrays["distances"], cluster, gallery.nearest,
                                             gallery.median, gallery.farthest, by_cluster[cluster])
        shown = [r for group in members.values() for r in group]
        if not shown:
            continue
        out_of_domain = np.mean([not truth[manifest["entries"][r]["file_name"]]["in_domain"] for r in shown])
        if min(out_of_domain, 1 - out_of_domain) >= config.cluster_review.simulated_mixed_share:
            decision = "mixed"
        else:
            decision = "discard" if out_of_domain > 0.5 else "keep"
        decisions.append({"cluster": cluster, "decision": decision})
    export = {"kind": "cluster_decisions", "run_id": record["clustering_id"], "batch": 0,
              "reviewer": "simulated: majority of the shown gallery members out of domain, mixed when the minority "
                          "is large (their truth only)",
              "decisions": decisions}
    return atomic_write_json(out_path, export, indent=1)


def simulated_image_decisions(config: FilterRunConfig, page: dict, out_path: Path) -> Path:
    """The simulated reviewer of the image page: for each image the page shows (and only those), keep when its
    truth says in domain, discard otherwise, as a person looking at that one thumbnail would."""
    truth = load_truth(config.input.truth_file)
    _, manifest = load_embeddings(Paths(config.work_dir).features)
    decisions = [{"row": int(r), "decision": "keep" if truth[manifest["entries"][r]["file_name"]]["in_domain"]
                  else "discard"} for r in page["rows"]]
    export = {"kind": "image_decisions", "run_id": page["page_id"], "batch": 0,
              "reviewer": "simulated: each shown image by its truth only", "decisions": decisions}
    return atomic_write_json(out_path, export, indent=1)
