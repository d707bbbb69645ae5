"""Every knob of the curation funnel (paper, Amateur Drawing Dataset section), as typed config values.

Defaults follow the paper where it says something: a ResNet-50 (2048-d pooled features), k = 100 clusters,
near-duplicates under a Euclidean distance of 0.5, seven manual-review reasons. CPU-scale configs in
``configs/filter/`` swap in a lighter trunk and lower resolution.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator, model_validator

from amateur_drawings.config.base import StrictModel
from amateur_drawings.errors import ConfigError
from amateur_drawings.util.fileio import read_json_file

TrunkName = Literal["resnet50", "resnet18", "tiny"]


class AugmentConfig(StrictModel):
    """SimCLR's two-view augmentations (Chen et al. 2020, Appendix A), plus an optional perspective warp."""

    resolution_px: int = Field(default=224, ge=16, le=1024)
    min_crop_scale: float = Field(default=0.2, gt=0.0, le=1.0)
    flip_prob: float = Field(default=0.5, ge=0.0, le=1.0)
    #: brightness, contrast, saturation, hue (SimCLR: 0.8, 0.8, 0.8, 0.2 at strength 1; MoCo v2: 0.4, 0.4, 0.4, 0.1).
    color_jitter: tuple[float, float, float, float] = (0.4, 0.4, 0.4, 0.1)
    color_jitter_prob: float = Field(default=0.8, ge=0.0, le=1.0)
    grayscale_prob: float = Field(default=0.2, ge=0.0, le=1.0)
    blur_prob: float = Field(default=0.5, ge=0.0, le=1.0)
    #: Not in SimCLR; a re-photographed sheet differs from the first photo mostly by perspective.
    perspective_prob: float = Field(default=0.0, ge=0.0, le=1.0)
    perspective_distortion: float = Field(default=0.2, ge=0.0, le=1.0)
    #: Not in SimCLR either: JPEG re-compression at a quality drawn from ``jpeg_quality`` (a re-upload's nuisance).
    jpeg_prob: float = Field(default=0.0, ge=0.0, le=1.0)
    jpeg_quality: tuple[int, int] = (40, 90)
    #: Re-upload nuisances beyond SimCLR: a turn by up to ``rotation_deg`` (a phone held askew), and a photo of
    #: a screen (``screen_prob``: moire fringes, glare, a cool cast, sensor noise; :class:`ScreenPhoto`).
    rotation_prob: float = Field(default=0.0, ge=0.0, le=1.0)
    rotation_deg: float = Field(default=10.0, ge=0.0, le=45.0)
    screen_prob: float = Field(default=0.0, ge=0.0, le=1.0)

    @model_validator(mode="after")
    def _quality_range(self):
        low, high = self.jpeg_quality
        if not 1 <= low <= high <= 100:
            raise ValueError(f"jpeg_quality must be (low, high) with 1 <= low <= high <= 100, got {self.jpeg_quality}")
        return self


class EmbedModelConfig(StrictModel):
    trunk: TrunkName = "resnet50"
    #: A local torchvision state dict (ImageNet weights) to start from; nothing is ever downloaded.
    imagenet_weights: str | None = None
    projection_hidden_dim: int = Field(default=2048, ge=8)
    projection_dim: int = Field(default=128, ge=8)


class MocoConfig(StrictModel):
    """MoCo v2 (He et al. 2020; Chen et al. 2020b): a queue of negatives from a momentum encoder."""

    enabled: bool = False
    queue_size: int = Field(default=4096, ge=16)
    momentum: float = Field(default=0.99, ge=0.0, lt=1.0)


class EmbedTrainConfig(StrictModel):
    model: EmbedModelConfig = EmbedModelConfig()
    augment: AugmentConfig = AugmentConfig()
    moco: MocoConfig = MocoConfig()
    steps: int = Field(default=1000, ge=0)
    batch_size: int = Field(default=64, ge=2)
    #: The trainer's optimizers: SGD with momentum (SimCLR/MoCo use SGD or LARS at large batches) or AdamW, which
    #: converges in fewer steps at CPU-sized batches (use a learning rate around 1e-3 with it).
    optimizer: Literal["sgd", "adam", "adamw"] = "sgd"
    learning_rate: float = Field(default=0.03, gt=0.0)
    momentum: float = Field(default=0.9, ge=0.0, lt=1.0)
    weight_decay: float = Field(default=1e-4, ge=0.0)
    temperature: float = Field(default=0.2, gt=0.0)
    checkpoint_every_steps: int = Field(default=50, ge=1)
    #: Crops are decoded once and kept in memory at this long side (pixels), so that steps are not I/O bound.
    cache_long_side_px: int = Field(default=96, ge=16)
    #: At most this many crops are used for training (a random subset, fixed by ``seed``); None: all.
    max_train_images: int | None = Field(default=None, ge=2)
    seed: int = 0
    threads: int | None = Field(default=None, ge=1)
    #: Write a metrics line (``metrics.jsonl``) every N steps.
    log_every_steps: int = Field(default=10, ge=1)
    #: Evaluate the label-free view-retrieval metrics every N steps (0: only after the last step).
    eval_every_steps: int = Field(default=0, ge=0)
    #: How many crops the view-retrieval evaluation uses (a fixed subset, drawn with ``seed``).
    eval_images: int = Field(default=256, ge=2)
    #: "auto": cuda when available, else cpu (the trainer's rule).
    device: str = "auto"
    #: On a CPU, training is refused before it starts when a measured step times ``steps`` comes to more than this
    #: many hours (:func:`filtering.embed_train.check_cpu_time`; the paper's 20,000 ResNet-50 steps are a GPU job).
    max_cpu_hours: float = Field(default=2.0, gt=0.0)
    #: DataLoader worker processes making the augmented views (0: in the training process). On 2 cores one
    #: worker overlaps augmentation with the step; the views do not depend on it (seeded per sample).
    num_workers: int = Field(default=0, ge=0)


class ExtractConfig(StrictModel):
    batch_size: int = Field(default=64, ge=1)
    #: Images per shard of the per-image stages (embeddings here, the image signals too): a shard is one engine task,
    #: written when finished (a killed run resumes at the first shard not written) and the unit in which the arrays
    #: are read back, so it bounds their memory: about 8 KB an image per 2048-d embedding, 13 KB of signals.
    shard_size: int = Field(default=4096, ge=1)
    #: L2-normalise features before writing. The paper's 0.5 Euclidean threshold is a cosine of 0.875 with it and
    #: depends on feature scale without it; the choice is recorded in the manifest and checked downstream.
    l2_normalize: bool = True
    #: Crop to the annotation's bbox when there is one (the paper embeds bbox crops).
    crop_to_bbox: bool = True
    bbox_margin: float = Field(default=0.05, ge=0.0, le=1.0)
    #: Also embed every item's whole image (same model, the whole image resized; ``embed/features_whole/``) when
    #: the items are box crops: the ``whole_embedding`` near-duplicate feature, on which byte-identical or
    #: re-photographed uploads agree even when each uploader drew another box.
    whole_image: bool = True
    #: Average-pool the trunk's last feature map over a ``pool_grid`` x ``pool_grid`` grid and concatenate
    #: (``feature_dim * pool_grid**2`` dims). 1: the paper's globally pooled features. A grid keeps the layout of
    #: the strokes, which tells a re-photo of one sheet from another drawing of the same kind once a small CPU
    #: trunk's pooled features cannot (recorded in the manifest).
    pool_grid: int = Field(default=1, ge=1, le=8)
    #: Resolution fed to the trunk; None: the resolution the model was trained at.
    resolution_px: int | None = Field(default=None, ge=16)
    threads: int | None = Field(default=None, ge=1)


class EngineConfig(StrictModel):
    """Where the per-image work (signals, embedding extraction) runs, a task per shard (:mod:`filtering.engine`):
    ``None``, this process (nothing to start); ``local:N``, a Dask cluster of ``N`` worker processes started for the
    stage; else a running Dask scheduler's address, e.g. ``tcp://10.0.0.5:8786``."""

    address: str | None = None
    #: Threads of each worker of a ``local:N`` cluster (a task itself uses ``extract.threads`` torch threads).
    threads_per_worker: int = Field(default=1, ge=1)


class ClusterGalleryConfig(StrictModel):
    nearest: int = Field(default=6, ge=0)
    median: int = Field(default=3, ge=0)
    farthest: int = Field(default=6, ge=0)
    thumbnail_px: int = Field(default=112, ge=16)


class ClusterConfig(StrictModel):
    num_clusters: int = Field(default=100, ge=1)
    #: When set, k = round(N / images_per_cluster) instead of ``num_clusters`` (small clusters at any N).
    images_per_cluster: int | None = Field(default=None, ge=1)
    #: What is clustered: the box-crop ``embedding`` (the paper), or ``embedding_and_statistics``: the embedding
    #: beside the whole-image statistics of :mod:`filtering.signals` (:func:`filtering.ood.image_features`), which
    #: keep photos, screenshots and printed pages apart from paper with strokes even when the embedding is small.
    features: Literal["embedding", "embedding_and_statistics"] = "embedding"
    iterations: int = Field(default=20, ge=1)
    #: faiss trains on at most ``num_clusters * max_points_per_centroid`` points and silently subsamples above
    #: that. Here the subsample is drawn by us (with ``seed``) and recorded, so faiss never subsamples again.
    max_points_per_centroid: int = Field(default=256, ge=1)
    redo: int = Field(default=1, ge=1)
    seed: int = 0
    #: With ``images_per_cluster`` (k grows with N) a flat k-means costs N x k distances a pass: quadratic in N.
    #: Past ``cell_rows`` rows the rows are first split into cells of at most ``cell_rows`` by a k-means tree (at
    #: most ``cell_branching`` parts a node, each trained on ``cell_points_per_part`` points a part), and each cell
    #: is clustered on its own (k = its rows / images_per_cluster): cost per row and memory (one cell's features)
    #: stay flat in N (:func:`filtering.cluster.cluster_in_cells`). None: always one flat k-means.
    cell_rows: int | None = Field(default=1024, ge=2)
    cell_branching: int = Field(default=16, ge=2)
    cell_points_per_part: int = Field(default=64, ge=1)
    #: Rows assigned to their nearest centroid at a time (memory: this many rows of features).
    assign_batch_size: int = Field(default=8192, ge=1)
    #: For each cluster, how many nearest other clusters (by centroid) dedup searches across.
    neighbour_clusters: int = Field(default=3, ge=0)
    gallery: ClusterGalleryConfig = ClusterGalleryConfig()
    threads: int | None = Field(default=None, ge=1)


#: The near-duplicate rule calibrated on a labelled stream (clauses OR-ed, bounds in a clause AND-ed;
#: :func:`filtering.dedup.rule_matches`): `amateur-drawings filter stream runs/calib --num 1000 --seed 0`, `filter run
#: configs/filter/stream_cpu.yaml` on it, then `amateur-drawings filter calibrate` (docs/curation.md,
#: "Calibrating the near-duplicate rule") at target precision 0.995: precision 1.0, recall 0.964 of the 168 true pairs
#: among that stream's drawings.
CALIBRATED_RULE: tuple[dict[str, float], ...] = (
    {"same_file_min": 1.0}, {"matches_min": 15.0}, {"matches_min": 8.0, "phash_max": 8.0})


class CandidateSearchConfig(StrictModel):
    """How ``dedup.method: signals`` finds each row's nearest rows by hash and by embedding
    (:func:`filtering.dedup.candidate_search_plan`; the parameters used are recorded in ``dedup/groups.json``)."""

    #: ``exact``: flat indexes, every row against every row (quadratic). ``ivf``: faiss IVF indexes (``lists``
    #: inverted lists, ``probes`` of them searched). ``auto``: ``ivf`` from ``ivf_from_rows`` rows on, else exact.
    method: Literal["auto", "exact", "ivf"] = "auto"
    #: The switch of ``auto``: from here on the flat search's quadratic cost passes IVF's training and IVF at the
    #: default probes finds >= 0.99 of the exact search's true pairs (``bench/bench_curation_scale.py``).
    ivf_from_rows: int = Field(default=20_000, ge=1)
    #: None: ``4 * sqrt(rows)``.
    lists: int | None = Field(default=None, ge=1)
    #: Chosen on the recall-against-exact curve of ``bench/bench_curation_scale.py`` (docs/results/curation.md, "Candidate
    #: search past the switch"): the fewest probes finding >= 0.99 of the exact search's true pairs at 100,000 rows
    #: (1,265 lists, re-ranked from 8x: 64 probes 0.9886, 128 0.9898, 256 0.9904, at 192, 259 and 464 CPU s; exact
    #: 1,126); at 30,000 rows 64 probes found 0.9958.
    probes: int = Field(default=256, ge=1)
    #: An embedding query takes ``rerank`` times its neighbours from the index (searched in 128 PCA dimensions) and keeps
    #: the nearest of them by the full vectors; 0: the index's order. At 30,000 rows (7,498 of a 10,000-upload run's
    #: rows and distractors, 64 probes) IVF found 0.975 of the exact search's true pairs without it (0.977 at 256
    #: probes: the PCA, not the probes, lost them), 0.994 re-ranked from 4 times, 0.996 from 8 times (35, 35 and
    #: 38 CPU s; exact 114).
    rerank: int = Field(default=8, ge=0)
    seed: int = 0


class DedupConfig(StrictModel):
    #: ``signals`` (default): candidate pairs from file hashes, tolerant perceptual hashes and the embedding, each
    #: decided by ``rule`` over the joined pair features (:data:`filtering.dedup.PAIR_FEATURES`: identical bytes,
    #: pHash and ink pHash distances, ORB matches agreeing with one homography, relative embedding distance),
    #: grouped so that every member is a duplicate of its group's kept image, the best copy by resolution and
    #: sharpness (:func:`filtering.copy_choice.leader_groups`). The other methods are the paper's embedding threshold.
    method: Literal["signals", "clusters", "ivf", "exact"] = "signals"
    #: ``signals``: each row's nearest rows per hash and per query variant (and by embedding) that are verified.
    candidate_neighbours: int = Field(default=2, ge=1)
    candidate_search: CandidateSearchConfig = CandidateSearchConfig()
    rule: list[dict[str, float]] = Field(default_factory=lambda: [dict(c) for c in CALIBRATED_RULE])

    @field_validator("rule")
    @classmethod
    def _rule_keys(cls, rule: list[dict[str, float]]) -> list[dict[str, float]]:
        from filtering.dedup import PAIR_FEATURES

        for number, clause in enumerate(rule):
            for key in clause:
                name, _, side = key.rpartition("_")
                if name not in PAIR_FEATURES or side not in ("max", "min"):
                    raise ValueError(f"rule[{number}] key {key!r}: expected FEATURE_max or FEATURE_min with FEATURE one "
                                     f"of {', '.join(PAIR_FEATURES)}")
            if not clause:
                raise ValueError(f"rule[{number}] is empty (it would match every pair)")
        return rule
    #: Pairs closer than this Euclidean distance are near-duplicates (paper: 0.5). faiss range search takes the
    #: squared radius; :mod:`filtering.dedup` squares it in exactly one place.
    threshold: float = Field(default=0.5, gt=0.0)
    #: How the threshold used is chosen. ``fixed``: ``threshold`` as is (the paper's 0.5 belongs to its ResNet-50
    #: features, L2-normalised). ``otsu``: calibrated on this embedding, Otsu's split of the log histogram of
    #: nearest-neighbour distances (re-uploads form the left mode), times ``threshold_scale``. ``percentile``: the
    #: ``threshold_percentile``-th percentile of those distances, times ``threshold_scale``. Calibrated thresholds
    #: are capped at the ``threshold_max_fraction`` quantile of the distances and recorded in ``dedup/`` next to
    #: what ``threshold`` would have removed.
    threshold_rule: Literal["fixed", "otsu", "percentile"] = "fixed"
    threshold_percentile: float = Field(default=10.0, gt=0.0, lt=100.0)
    threshold_scale: float = Field(default=1.0, gt=0.0)
    threshold_max_fraction: float = Field(default=0.5, gt=0.0, le=1.0)
    #: The embedding-threshold methods: ``clusters``: each cluster against itself and its
    #: ``cluster.neighbour_clusters`` nearest clusters; ``ivf``: one faiss IVF index (for millions); ``exact``: all
    #: pairs (the reference, quadratic). Their pairs are grouped by connected components.
    ivf_lists: int = Field(default=1024, ge=1)
    ivf_probes: int = Field(default=8, ge=1)
    query_batch_size: int = Field(default=16384, ge=1)
    #: Embedding-threshold methods: which member of a group is kept: the largest resolution (width * height); ties
    #: go to the first upload (lowest row). (``signals`` keeps the best copy by resolution and sharpness.)
    keep_rule: Literal["largest_resolution", "first"] = "largest_resolution"
    gallery_groups: int = Field(default=24, ge=0)
    histogram_bins: int = Field(default=50, ge=2)
    threads: int | None = Field(default=None, ge=1)


class ImageReviewConfig(StrictModel):
    """Per-image out-of-domain scores (:mod:`filtering.ood`) and the image page ``cluster/images.html``."""

    enabled: bool = True
    folds: int = Field(default=5, ge=2)
    regularization: float = Field(default=1.0, gt=0.0)
    #: Weight of the box-crop embedding beside the whole-image statistics in the classifier (0: statistics only).
    embedding_weight: float = Field(default=1.0, ge=0.0)
    #: In-domain score below which an image of a kept cluster is disputed (and at or above which one of a
    #: discarded cluster is).
    threshold: float = Field(default=0.5, gt=0.0, lt=1.0)
    #: At most this share of the embedded rows goes on the image page (the reviewer's extra work) ...
    max_fraction: float = Field(default=0.15, gt=0.0, le=1.0)
    #: ... or this many, when that is more: one review page's worth (``review.batch_size``'s 200). A small folder's
    #: 15% is a handful of images (17 of 115) and leaves most members of its mixed clusters undecided, to reach
    #: the review pages, where every image is looked at anyway.
    min_count: int = Field(default=200, ge=0)
    thumbnail_px: int = Field(default=96, ge=16)
    #: Clusters marked mixed are re-clustered (k-means on the classifier's features) into sub-clusters of about
    #: this many members; the page shows ``sub_cluster_shown`` of each, grouped by sub-cluster, and the members not
    #: shown follow the decisions on their shown ones (all kept or all discarded when those agree, by their score
    #: when not; :func:`filtering.ood.follow_sub_clusters`). 0: every member of a mixed cluster is shown.
    sub_cluster_size: int = Field(default=0, ge=0)
    sub_cluster_shown: int = Field(default=3, ge=1)
    #: Decisions exported from the image page (``file`` mode); without them the cluster decisions stand.
    decisions_file: str | None = None
    seed: int = 0


class ReviewConfig(StrictModel):
    batch_size: int = Field(default=200, ge=1)
    thumbnail_px: int = Field(default=160, ge=16)


class InputConfig(StrictModel):
    """Either an image folder (every image file below it) or a COCO file (with ``images_dir`` as its root)."""

    images_dir: str
    coco_file: str | None = None
    #: The upload stream's truth file, to score the funnel (``amateur_drawings.synth.uploads``); optional.
    truth_file: str | None = None


class ClusterReviewConfig(StrictModel):
    """Where the keep/discard decisions on clusters come from in ``filter run``.

    ``file``: a decisions export made in the gallery (``decisions_file``); the run stops after clustering when
    it is missing. ``simulated``: a reviewer who sees exactly the gallery members of each cluster (``nearest``,
    ``median``, ``farthest`` of ``cluster.gallery``) and discards the cluster when more than half of those shown
    members are out of domain by the truth file; it reads no other member's label (for scoring the method on
    synthetic streams only; :func:`filtering.simulated_reviewer.simulated_cluster_decisions`).
    """

    source: Literal["file", "simulated"] = "file"
    decisions_file: str | None = None
    undecided: Literal["error", "keep", "discard"] = "error"
    #: The simulated reviewer marks a cluster ``mixed`` when the minority among its shown members is at least this
    #: share (above 0.5: never).
    simulated_mixed_share: float = Field(default=0.2, gt=0.0)


class FilterRunConfig(StrictModel):
    input: InputConfig
    work_dir: str
    #: An existing embedding checkpoint to use instead of training one (``embed.steps`` is then ignored).
    checkpoint: str | None = None
    embed: EmbedTrainConfig = EmbedTrainConfig()
    extract: ExtractConfig = ExtractConfig()
    cluster: ClusterConfig = ClusterConfig()
    cluster_review: ClusterReviewConfig = ClusterReviewConfig()
    image_review: ImageReviewConfig = ImageReviewConfig()
    dedup: DedupConfig = DedupConfig()
    review: ReviewConfig = ReviewConfig()
    engine: EngineConfig = EngineConfig()

    @model_validator(mode="after")
    def _simulated_needs_truth(self):
        if self.cluster_review.source == "simulated" and not self.input.truth_file:
            raise ValueError("cluster_review.source 'simulated' needs input.truth_file")
        return self


def read_stage_record(path: Path, missing: str, required: bool = True) -> dict | None:
    """A stage's JSON record at ``path``; when absent, a ConfigError ``"{path}: {missing}"`` if ``required``,
    else None. The one reader of the stage records (``signals.json``, ``clustering.json``)."""
    if not path.exists():
        if required:
            raise ConfigError(f"{path}: {missing}")
        return None
    return read_json_file(path, "stage record", ConfigError)
