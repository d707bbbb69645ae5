"""Clean-pool review: pages in a real browser, import, the clean_pool.json manifest that `data split` consumes."""

import json

import pytest

from amateur_drawings.dataset_tools.clean_pool import (CLEAN_POOL_FILE, finalize_clean_pool, import_clean_decisions,
                                         write_clean_review)
from amateur_drawings.cli.main import main
from amateur_drawings.coco import load_coco
from amateur_drawings.review import DecisionError
from amateur_drawings.dataset_tools.splits import load_split


@pytest.fixture(scope="module")
def synth_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("clean_synth")
    assert main(["synth", str(out), "--num", "6", "--seed", "2", "--no-noise",
                 "--set", "photo.image_long_side_px=160"]) == 0
    return out


def test_review_in_headless_chromium_then_split_from_the_clean_pool(synth_dir, tmp_path, browser_page,
                                                                    download_export, capsys):
    annotations = synth_dir / "annotations.json"
    review_dir = tmp_path / "review"
    assert main(["data", "review", str(annotations), "--images", str(synth_dir / "images"),
                 "--out", str(review_dir), "--batch-size", "4"]) == 0
    record = json.loads((review_dir / "review.json").read_text())
    assert [len(b["image_ids"]) for b in record["batches"]] == [4, 2]
    first_ids = record["batches"][0]["image_ids"]
    page = browser_page
    page.goto((review_dir / "batch_000.html").as_uri())
    assert page.locator(".card").count() == 4
    assert page.locator(".card img").first.get_attribute("src").startswith("data:image/jpeg;base64,")
    # image 1: accept; image 2: fused limbs + joints off, with a note; image 3: accept; image 4 left undecided
    # (a reason's number moves on like a decision key; Shift + the number adds a reason and stays)
    page.keyboard.press("a")
    page.keyboard.press("Shift+Digit3")
    page.keyboard.press("t")
    page.keyboard.type("left arm merged")
    page.keyboard.press("Escape")
    exported = download_export(page, ["4", "a"], tmp_path / "export.json")
    assert page.errors == []

    assert main(["data", "review-import", str(review_dir), str(exported)]) == 0
    assert "3 decision(s) imported; 2 accepted, 1 rejected, 3 undecided" in capsys.readouterr().out
    assert import_clean_decisions(review_dir, [exported]) == 0  # the same file again appends nothing
    # the old spelling still works, and says the new one
    assert main(["data", "clean-import", str(review_dir), str(exported)]) == 0
    captured = capsys.readouterr()
    assert "0 decision(s) imported; 2 accepted" in captured.out
    assert "`amateur-drawings data clean-import` is now `amateur-drawings data review-import`" in captured.err
    summary = json.loads((review_dir / "rejections.json").read_text())
    reasons = {r["reason"]: r["images"] for r in summary["reasons"]}
    assert reasons == {"mask_misses_figure": 0, "mask_includes_background": 0, "limbs_fused": 1,
                       "joints_off_figure": 1}
    assert summary["notes"] == [{"image_id": first_ids[1], "note": "left arm merged"}]
    assert "| Limbs fused together | 1 | 100.0% |" in (review_dir / "rejections.md").read_text()

    dataset = load_coco(annotations)
    clean = load_split(review_dir / CLEAN_POOL_FILE, dataset.image_ids)
    assert clean.image_ids == tuple(sorted([first_ids[0], first_ids[2]]))
    splits_dir = tmp_path / "splits"
    assert main(["data", "split", str(annotations), "--out", str(splits_dir), "--val-size", "1", "--pool-size", "1",
                 "--sizes", "1", "--clean-ids", str(review_dir / CLEAN_POOL_FILE)]) == 0
    val = load_split(splits_dir / "val.json").image_ids
    pool = load_split(splits_dir / "train_pool.json").image_ids
    assert set(val + pool) == set(clean.image_ids)


def test_exports_of_another_review_are_refused(synth_dir, tmp_path):
    dataset = load_coco(synth_dir / "annotations.json")
    first = write_clean_review(dataset, synth_dir / "images", tmp_path / "a", dataset.image_ids[:2])
    write_clean_review(dataset, synth_dir / "images", tmp_path / "b", dataset.image_ids[2:4])
    export = tmp_path / "export.json"
    export.write_text(json.dumps({"kind": "clean_decisions", "run_id": first["review_id"],
                                  "files_fingerprint": first["files_fingerprint"], "decisions": [
        {"image_id": dataset.image_ids[0], "decision": "accept", "reasons": []}]}))
    with pytest.raises(DecisionError, match="made for clean-pool review"):
        import_clean_decisions(tmp_path / "b", [export])
    assert import_clean_decisions(tmp_path / "a", [export]) == 1
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"kind": "clean_decisions", "run_id": first["review_id"],
                              "files_fingerprint": first["files_fingerprint"], "decisions": [
        {"image_id": dataset.image_ids[1], "decision": "reject", "reasons": []}]}))
    with pytest.raises(DecisionError, match=r"bad.json: decisions\[0\]: decision 'reject'"):
        import_clean_decisions(tmp_path / "a", [bad])
    assert finalize_clean_pool(tmp_path / "a")["accepted"] == 1


def test_unknown_ids_and_missing_review_are_clear_errors(synth_dir, tmp_path, capsys):
    dataset = load_coco(synth_dir / "annotations.json")
    with pytest.raises(Exception, match="not in the dataset"):
        write_clean_review(dataset, synth_dir / "images", tmp_path / "x", [999999])
    assert main(["data", "review-import", str(tmp_path / "nowhere")]) == 1
    assert "no clean-pool review here" in capsys.readouterr().err
