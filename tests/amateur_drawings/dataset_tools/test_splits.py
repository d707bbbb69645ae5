import json

import pytest

from amateur_drawings.errors import SplitError
from amateur_drawings.dataset_tools.splits import SplitConfig, load_split, make_splits, write_splits

IDS = list(range(1, 301))
CONFIG = SplitConfig(val_size=50, pool_size=200, train_sizes=(10, 100, 50, 200), seed=3)


def test_val_and_pool_disjoint_and_sized():
    splits = make_splits(IDS, CONFIG)
    val, pool = set(splits["val"].image_ids), set(splits["train_pool"].image_ids)
    assert len(val) == 50 and len(pool) == 200
    assert not val & pool
    assert set(splits["clean_pool"].image_ids) == val | pool
    assert set(splits["noisy_pool"].image_ids) == set(IDS) - val


def test_training_sets_are_nested_and_inside_pool():
    splits = make_splits(IDS, CONFIG)
    sizes = CONFIG.train_sizes
    assert sizes == (10, 50, 100, 200)  # sorted on load
    pool = set(splits["train_pool"].image_ids)
    previous: set[int] = set()
    for size in sizes:
        current = set(splits[f"train_{size}"].image_ids)
        assert len(current) == size
        assert previous <= current <= pool
        previous = current


def test_seeded_and_seed_sensitive():
    first, again = make_splits(IDS, CONFIG), make_splits(list(reversed(IDS)), CONFIG)
    assert first["val"] == again["val"] and first["train_10"] == again["train_10"]
    other = make_splits(IDS, CONFIG.model_copy(update={"seed": 4}))
    assert other["val"].image_ids != first["val"].image_ids


def test_clean_ids_restrict_val_and_pool():
    clean = list(range(1, 261))
    splits = make_splits(IDS, CONFIG, clean_image_ids=clean)
    assert set(splits["clean_pool"].image_ids) <= set(clean)
    assert set(splits["noisy_pool"].image_ids) == set(IDS) - set(splits["val"].image_ids)


def test_too_few_images_is_a_clear_error():
    with pytest.raises(SplitError, match="val_size 50 \\+ pool_size 200 = 250"):
        make_splits(IDS[:100], CONFIG)
    with pytest.raises(SplitError, match="exceed pool_size"):
        make_splits(IDS, SplitConfig(val_size=10, pool_size=20, train_sizes=(50,)))
    with pytest.raises(SplitError, match="not in the dataset"):
        make_splits(IDS, CONFIG, clean_image_ids=[9999])


def test_write_and_load_round_trip(tmp_path):
    splits = make_splits(IDS, CONFIG)
    index = write_splits(splits, tmp_path / "splits", source="ann.json")
    listing = json.loads(index.read_text())
    assert listing["splits"]["train_10"]["num_images"] == 10
    loaded = load_split(tmp_path / "splits" / "train_10.json", IDS)
    assert loaded == splits["train_10"]


def test_load_rejects_other_dataset_and_bad_files(tmp_path):
    splits = make_splits(IDS, CONFIG)
    write_splits(splits, tmp_path)
    with pytest.raises(SplitError, match="not in the dataset"):
        load_split(tmp_path / "val.json", IDS[:10])
    with pytest.raises(SplitError, match="different annotation file"):
        load_split(tmp_path / "val.json", IDS + [1000])
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(SplitError, match="bad.json"):
        load_split(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text(json.dumps({"format": "x"}))
    with pytest.raises(SplitError, match="format"):
        load_split(tmp_path / "other.json")
    with pytest.raises(SplitError, match="not found"):
        load_split(tmp_path / "missing.json")


def test_fit_to_small_dataset_keeps_proportion_and_nesting():
    from amateur_drawings.dataset_tools.splits import fit_to

    assert fit_to(CONFIG, 1000) == CONFIG
    small = fit_to(CONFIG, 25)
    assert small.val_size + small.pool_size == 25 and small.val_size == 5
    assert small.train_sizes == (10, 20)
    splits = make_splits(list(range(25)), small)
    assert set(splits["train_10"].image_ids) <= set(splits["train_20"].image_ids)
    with pytest.raises(SplitError):
        fit_to(CONFIG, 1)
