"""Tiny curation inputs shared by the curation and security tests: a synthetic upload stream at 64 px and a filter
config that trains and runs every stage in seconds. Imported by name (``from tiny_curation import ...``):
``tests/`` is on the path through ``tests/conftest.py``."""

from __future__ import annotations

from pathlib import Path


def write_tiny_stream(out: Path, num: int, num_unreadable: int = 0) -> Path:
    """``num`` images at 64 px from the synthetic upload stream (seed 3), ``num_unreadable`` of them truncated."""
    from amateur_drawings.synth import SynthConfig
    from amateur_drawings.synth.uploads import write_upload_stream

    write_upload_stream(out, num, seed=3, synth_config=SynthConfig.model_validate({"photo": {"image_long_side_px": 64}}),
                        num_unreadable=num_unreadable, progress=False)
    return out


def write_tiny_filter_config(tmp_path: Path, stream: Path, source: str = "simulated") -> Path:
    """``tmp_path/filter.yaml``: the stream's files, work in ``tmp_path/work``, tiny embedding and stages."""
    text = f"""
input: {{images_dir: {stream}, coco_file: {stream / 'annotations.json'}, truth_file: {stream / 'truth.json'}}}
work_dir: {tmp_path / 'work'}
embed:
  model: {{trunk: tiny, projection_hidden_dim: 32, projection_dim: 16}}
  augment: {{resolution_px: 32}}
  steps: 2
  batch_size: 4
  cache_long_side_px: 40
  threads: 1
extract: {{batch_size: 8, shard_size: 10, threads: 1}}
cluster: {{num_clusters: 3, neighbour_clusters: 1, gallery: {{nearest: 2, median: 1, farthest: 2, thumbnail_px: 32}}}}
dedup: {{threshold: 0.5}}
cluster_review: {{source: {source}}}
review: {{batch_size: 8, thumbnail_px: 32}}
"""
    path = tmp_path / "filter.yaml"
    path.write_text(text)
    return path
