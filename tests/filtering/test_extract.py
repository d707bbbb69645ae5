import json

import numpy as np
import pytest

from amateur_drawings.errors import ConfigError
from filtering import extract
from filtering.config import ExtractConfig
from filtering.embed_train import untrained_embedding_model
from filtering.extract import extract_embeddings, load_embeddings
from filtering.items import list_items


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    return untrained_embedding_model("tiny", 32, tmp_path_factory.mktemp("model") / "model.pt")


def test_unreadable_images_are_reported_and_skipped(tiny_stream, model_file, tmp_path):
    items = list_items(tiny_stream)
    extract_embeddings(model_file, tiny_stream, items, tmp_path, ExtractConfig(batch_size=5, shard_size=7),
                       progress=False)
    embeddings, manifest = load_embeddings(tmp_path)
    truth = {r["file_name"]: r for r in json.loads((tiny_stream / "truth.json").read_text())["images"]}
    unreadable = {f for f, r in truth.items() if r["kind"] == "unreadable"}
    assert {f["file_name"] for f in manifest["failures"]} == unreadable
    assert all(f["error"] for f in manifest["failures"])
    assert embeddings.shape == (len(items) - len(unreadable), 128) == (manifest["num_embedded"], 128)
    assert [e["file_name"] for e in manifest["entries"]] == [i.file_name for i in items
                                                             if i.file_name not in unreadable]
    assert manifest["l2_normalized"] is True
    np.testing.assert_allclose(np.linalg.norm(embeddings, axis=1), 1.0, atol=1e-5)


def test_normalisation_is_an_explicit_recorded_choice(tiny_stream, model_file, tmp_path):
    items = list_items(tiny_stream)[:6]
    extract_embeddings(model_file, tiny_stream, items, tmp_path, ExtractConfig(l2_normalize=False), progress=False)
    embeddings, manifest = load_embeddings(tmp_path)
    assert manifest["l2_normalized"] is False
    assert not np.allclose(np.linalg.norm(embeddings, axis=1), 1.0)
    with pytest.raises(ConfigError, match="l2_normalized"):  # never mix shards of two settings
        extract_embeddings(model_file, tiny_stream, items, tmp_path, ExtractConfig(l2_normalize=True),
                           progress=False)


def test_a_killed_extraction_resumes_where_it_stopped(tiny_stream, model_file, tmp_path, monkeypatch):
    items = list_items(tiny_stream)
    config = ExtractConfig(batch_size=4, shard_size=5)
    extract_embeddings(model_file, tiny_stream, items, tmp_path / "whole", config, progress=False)
    whole, whole_manifest = load_embeddings(tmp_path / "whole")

    real = extract._embed_shard
    calls = []

    def killed_after_two(*args, **kwargs):
        if len(calls) == 2:
            raise KeyboardInterrupt  # the process dies in the middle of the third shard
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(extract, "_embed_shard", killed_after_two)
    with pytest.raises(KeyboardInterrupt):
        extract_embeddings(model_file, tiny_stream, items, tmp_path / "split", config, progress=False)
    assert not (tmp_path / "split" / "manifest.json").exists()
    assert len(list((tmp_path / "split").glob("shard_*.json"))) == 2

    resumed_calls = []
    monkeypatch.setattr(extract, "_embed_shard", lambda *a, **k: resumed_calls.append(1) or real(*a, **k))
    extract_embeddings(model_file, tiny_stream, items, tmp_path / "split", config, progress=False)
    assert len(resumed_calls) == 5 - 2  # 24 items in shards of 5: only the three missing shards
    split, split_manifest = load_embeddings(tmp_path / "split")
    np.testing.assert_allclose(split, whole, atol=1e-6)
    assert split_manifest["entries"] == whole_manifest["entries"]


def test_coco_items_are_bbox_crops(tmp_path, model_file):
    from amateur_drawings.synth import SynthConfig, write_dataset

    annotations = write_dataset(tmp_path / "data", 3, seed=0, noisy=False, progress=False,
                                config=SynthConfig.model_validate({"photo": {"image_long_side_px": 64}}))
    items = list_items(tmp_path / "data" / "images", annotations)
    assert items and all(i.bbox_xywh is not None and i.annotation_id is not None for i in items)
    extract_embeddings(model_file, tmp_path / "data" / "images", items, tmp_path / "features", progress=False)
    embeddings, manifest = load_embeddings(tmp_path / "features")
    assert len(embeddings) == len(items) and manifest["crop_to_bbox"] is True
    assert manifest["entries"][0]["bbox_xywh"] == list(items[0].bbox_xywh)


def test_ranks_split_the_shards_and_rank_zero_writes_the_manifest(tiny_stream, model_file, tmp_path, monkeypatch):
    items = list_items(tiny_stream)
    config = ExtractConfig(batch_size=4, shard_size=5)
    extract_embeddings(model_file, tiny_stream, items, tmp_path / "single", config, progress=False)
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv("RANK", "1")  # as under torchrun --nproc_per_node 2
    assert extract_embeddings(model_file, tiny_stream, items, tmp_path / "ranks", config, progress=False) is None
    assert sorted(p.name for p in (tmp_path / "ranks").glob("shard_*.json")) == ["shard_00001.json",
                                                                                 "shard_00003.json"]
    monkeypatch.setenv("RANK", "0")
    assert extract_embeddings(model_file, tiny_stream, items, tmp_path / "ranks", config, progress=False)
    np.testing.assert_allclose(load_embeddings(tmp_path / "ranks")[0], load_embeddings(tmp_path / "single")[0],
                               atol=1e-6)


def test_grid_pooling_keeps_the_layout_and_is_recorded(tiny_stream, model_file, tmp_path):
    import torch

    from filtering.embed_model import build_trunk, grid_features

    items = list_items(tiny_stream)[:6]
    extract_embeddings(model_file, tiny_stream, items, tmp_path / "grid", ExtractConfig(pool_grid=2), progress=False)
    embeddings, manifest = load_embeddings(tmp_path / "grid")
    assert manifest["pool_grid"] == 2 and manifest["feature_dim"] == 128 * 4 == embeddings.shape[1]
    np.testing.assert_allclose(np.linalg.norm(embeddings, axis=1), 1.0, atol=1e-5)
    # the mean of the four cells is the globally pooled feature (the paper's), for both trunk kinds
    for name in ("tiny", "resnet18"):
        trunk = build_trunk(name).eval()
        images = torch.randn(2, 3, 64, 64)
        with torch.no_grad():
            cells = grid_features(trunk, images, 2).reshape(2, -1, 4)
            torch.testing.assert_close(cells.mean(dim=2), grid_features(trunk, images, 1), atol=1e-5, rtol=1e-4)
