"""Defect 2 of issue 13: no script planted in data runs in any of the toolkit's HTML pages.

Payloads go into every free-text and data field a page can show (file names, category, attribute keys and values,
run ids, captions, notes); each page is opened in headless Chromium and no dialog may fire. A separate test shows
that the Content-Security-Policy alone stops an inline handler that escaping had missed."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from amateur_drawings.cli.main import main

PAYLOADS = ('<img src=x onerror=alert("img")>', '"><svg onload=alert("svg")>', "'><script>alert('script')</script>",
            "<iframe src=javascript:alert('iframe')>", '[link](javascript:alert("md"))')


def _open(page, path: Path) -> list[str]:
    """Open ``path`` and return the messages of every dialog (alert, confirm, prompt) it raised."""
    dialogs: list[str] = []
    page.on("dialog", lambda dialog: (dialogs.append(dialog.message), dialog.dismiss()))
    page.goto(path.as_uri())
    page.wait_for_load_state("load")
    page.wait_for_timeout(200)  # onerror of a missing image fires after load
    for link in page.query_selector_all("a[href^='javascript:']"):
        link.click()  # a javascript: link must not run either
    page.wait_for_timeout(100)
    return dialogs


@pytest.fixture(scope="module")
def payload_data(tmp_path_factory) -> dict:
    """4 synthetic drawings whose file names, category name and attributes (keys and values) carry payloads, and an
    animation-success evaluation of them."""
    from amateur_drawings.synth import SynthConfig, write_dataset
    from eval.success.run import evaluate_run

    root = tmp_path_factory.mktemp("payloads")
    annotations = write_dataset(root / "data", 4, seed=2, config=SynthConfig.model_validate(
        {"photo": {"image_long_side_px": 96}}), noisy=False, progress=False)
    images_dir = root / "data" / "images"
    coco = json.loads(annotations.read_text())
    for number, image in enumerate(coco["images"]):
        new_name = f"{number}{PAYLOADS[number % 2]}.png"
        (images_dir / image["file_name"]).rename(images_dir / new_name)
        image["file_name"] = new_name
    for number, record in enumerate(coco["images"] + coco["annotations"]):  # both carry attributes
        attributes = record.setdefault("attributes", {})
        attributes.update(schema=PAYLOADS[number % 2], style=PAYLOADS[2 + number % 2], medium=PAYLOADS[4])
        attributes[PAYLOADS[3]] = PAYLOADS[number % 2]
    coco["categories"][0]["name"] = PAYLOADS[0]
    annotations.write_text(json.dumps(coco))
    sweep_dir = root / f"sweep{PAYLOADS[0].replace('/', '')}"
    for task, metrics in (("detector", {"bbox_mAP": 0.1, "segm_mAP": 0.05}), ("pose", {"keypoints_mAP": 0.1})):
        run_dir = sweep_dir / task / "size_2" / "seed_0"
        run_dir.mkdir(parents=True)
        (run_dir / "results.json").write_text(json.dumps({"best_metrics": metrics}))
    success_dir = sweep_dir / "success" / "size_2" / "seed_0"
    evaluate_run(success_dir, annotations, images_dir, detector="gt-mask28", pose="gt")
    return {"annotations": annotations, "images_dir": images_dir, "sweep_dir": sweep_dir, "success_dir": success_dir,
            "root": root}


def test_report_html_runs_no_script_from_attributes_or_paths(payload_data, tmp_path, browser_page):
    from eval.report import build_report

    paths = build_report(payload_data["sweep_dir"], tmp_path / "report.html", per_stage=2, tile_px=96)
    assert _open(browser_page, paths["html"]) == []
    text = paths["html"].read_text()
    assert "Success by synthetic attribute" in text and "Content-Security-Policy" in text
    assert "<img src=x" not in text and "<svg" not in text and "<script>" not in text
    body = browser_page.inner_text("body")
    assert PAYLOADS[0] in body  # shown as text, not dropped
    assert browser_page.evaluate("document.querySelector('img[src$=\"figure.png\"]').naturalWidth") > 0


def test_clean_review_page_runs_no_script_from_names_attributes_or_notes(payload_data, tmp_path, browser_page):
    out = tmp_path / "clean"
    assert main(["data", "review", str(payload_data["annotations"]), "--images",
                 str(payload_data["images_dir"]), "--out", str(out)]) == 0
    page_path = out / "batch_000.html"
    assert _open(browser_page, page_path) == []
    assert PAYLOADS[0] in browser_page.inner_text("body")
    # A note typed into the page comes back from localStorage on reload: still text.
    browser_page.keyboard.press("t")
    browser_page.keyboard.type(PAYLOADS[0] + PAYLOADS[2])
    browser_page.keyboard.press("Escape")
    dialogs = _open(browser_page, page_path)
    assert dialogs == [] and browser_page.input_value(".note") == PAYLOADS[0] + PAYLOADS[2]


def test_eval_review_page_runs_no_script_from_file_names_or_attributes(payload_data, tmp_path, browser_page):
    from eval.review import write_review_page

    page_path = write_review_page(payload_data["success_dir"], tmp_path / "review.html", size_px=96)
    assert _open(browser_page, page_path) == []
    assert PAYLOADS[0] in browser_page.inner_text("body")


def test_filter_gallery_and_review_batch_run_no_script_from_captions_or_run_ids(payload_data, tmp_path,
                                                                                 browser_page):
    import numpy as np

    from filtering.review_html import thumbnail_data_uri, write_cluster_gallery, write_review_batch

    uri = thumbnail_data_uri(np.full((8, 8, 3), 200, np.uint8), 8)
    captions = [f"row {n} · {payload}" for n, payload in enumerate(PAYLOADS)]
    gallery = write_cluster_gallery(tmp_path / "gallery.html", PAYLOADS[1], [
        {"cluster": 0, "size": 5, "mean_distance": 0.5, "groups": {"nearest": [(c, uri) for c in captions]}}])
    batch = write_review_batch(tmp_path / "batch.html", PAYLOADS[2], 0,
                               [{"index": n, "caption": c, "uri": uri} for n, c in enumerate(captions)])
    for page_path in (gallery, batch):
        assert _open(browser_page, page_path) == [], page_path.name
    assert PAYLOADS[0] in browser_page.inner_text("body")


def test_the_policy_alone_stops_a_handler_that_escaping_missed(tmp_path, browser_page):
    """Defence in depth: a card whose HTML carries a live handler (as if a caller forgot to escape) stays inert,
    while the page's own script (allowed by its hash) still works."""
    from amateur_drawings.review import Card, Choice, PageSpec, write_review_page
    from amateur_drawings.viz.webpage import csp_meta

    spec = PageSpec(kind="t", run_id="r", key_name="id", decisions=(Choice("k", "keep"),))
    page_path = write_review_page(tmp_path / "page.html", "t", spec, [
        Card(1, "one", '<img src=x onerror=alert("handler")><a href="javascript:alert(1)">x</a>')])
    assert _open(browser_page, page_path) == []
    browser_page.keyboard.press("k")
    assert browser_page.inner_text(".status") == "keep"
    plain = tmp_path / "plain.html"
    plain.write_text(f"<!DOCTYPE html><html><head>{csp_meta()}</head><body><script>alert('inline')</script>"
                     "<svg onload=alert('svg')></svg></body></html>")
    assert _open(browser_page, plain) == []


def test_annotation_editor_runs_no_script_from_names_categories_or_attributes(payload_data, tmp_path, browser_page):
    from amateur_drawings.annotate import CocoSource, EditorServer

    dialogs: list[str] = []
    browser_page.on("dialog", lambda dialog: (dialogs.append(dialog.message), dialog.dismiss()))
    editor = CocoSource(payload_data["annotations"], payload_data["images_dir"], tmp_path / "fixed.json")
    with EditorServer(editor) as server:
        browser_page.goto(server.url)
        browser_page.wait_for_selector("body[data-ready='1']", timeout=30000)
        labels = []
        for _ in range(4):  # every image of the dataset, each with its payload file name
            browser_page.wait_for_timeout(300)
            labels.append(browser_page.inner_text("#item-label"))
            browser_page.keyboard.press("n")
    assert dialogs == [] and browser_page.errors == []
    assert any(PAYLOADS[0] in label for label in labels) and any(PAYLOADS[1] in label for label in labels), labels
