import json

import numpy as np
import pytest

from filtering.review_html import (DecisionError, import_cluster_decisions, import_review_decisions,
                                   read_decision_log, thumbnail_data_uri, write_cluster_gallery, write_review_batch)

CLUSTERING = {"clustering_id": "aaaa000011112222", "num_clusters": 3}


def cluster_export(tmp_path, run_id, decisions, name="export.json"):
    path = tmp_path / name
    path.write_text(json.dumps({"kind": "cluster_decisions", "run_id": run_id, "batch": 0, "reviewer": "r",
                                "decisions": decisions}))
    return path


def test_decisions_for_another_clustering_are_refused(tmp_path):
    export = cluster_export(tmp_path, "ffff999988887777", [{"cluster": 0, "decision": "discard"}])
    with pytest.raises(DecisionError, match="made for clustering 'ffff999988887777', not for 'aaaa000011112222'"):
        import_cluster_decisions(export, CLUSTERING, tmp_path / "decisions.jsonl")
    assert not (tmp_path / "decisions.jsonl").exists()  # nothing appended


def test_cluster_decisions_append_and_the_latest_wins(tmp_path):
    log = tmp_path / "decisions.jsonl"
    first = cluster_export(tmp_path, CLUSTERING["clustering_id"],
                           [{"cluster": 0, "decision": "discard"}, {"cluster": 1, "decision": "keep"}], "a.json")
    second = cluster_export(tmp_path, CLUSTERING["clustering_id"], [{"cluster": 0, "decision": "keep"}], "b.json")
    assert import_cluster_decisions(first, CLUSTERING, log) == 2
    assert import_cluster_decisions(second, CLUSTERING, log) == 1
    assert len(log.read_text().splitlines()) == 3
    latest = read_decision_log(log, "clustering_id", CLUSTERING["clustering_id"], "cluster")
    assert {c: r["decision"] for c, r in latest.items()} == {0: "keep", 1: "keep"}
    with pytest.raises(DecisionError, match="not a cluster of"):
        import_cluster_decisions(cluster_export(tmp_path, CLUSTERING["clustering_id"],
                                                [{"cluster": 7, "decision": "keep"}]), CLUSTERING, log)


def test_review_decisions_need_known_reasons(tmp_path):
    path = tmp_path / "review.json"
    good = {"kind": "review_decisions", "run_id": "r1", "batch": 0, "decisions": [
        {"index": 4, "decision": "exclude", "reasons": ["vulgar", "not_freehand"], "note": "x"},
        {"index": 5, "decision": "keep", "reasons": []}]}
    path.write_text(json.dumps(good))
    assert import_review_decisions(path, "r1", {4, 5}, tmp_path / "log.jsonl") == 2
    with pytest.raises(DecisionError, match="review run"):
        import_review_decisions(path, "r2", {4, 5}, tmp_path / "log.jsonl")
    bad = dict(good, decisions=[{"index": 4, "decision": "exclude", "reasons": ["ugly"]}])
    path.write_text(json.dumps(bad))
    with pytest.raises(DecisionError, match="reasons"):
        import_review_decisions(path, "r1", {4, 5}, tmp_path / "log.jsonl")


def _pages(tmp_path):
    uri = thumbnail_data_uri(np.full((40, 30, 3), 200, np.uint8), 32)
    cards = [{"cluster": c, "size": 10 + c, "mean_distance": 0.5,
              "groups": {"nearest": [("row 1", uri)], "median": [], "farthest": [("row 2", uri)]}} for c in range(3)]
    gallery = write_cluster_gallery(tmp_path / "gallery.html", CLUSTERING["clustering_id"], cards)
    review = write_review_batch(tmp_path / "batch_000.html", "r1", 0,
                                [{"index": i, "caption": f"row {i}", "uri": uri} for i in (4, 5, 6)])
    return gallery, review


def test_pages_are_self_contained(tmp_path):
    for page in _pages(tmp_path):
        text = page.read_text()
        assert "data:image/jpeg;base64," in text and "http://" not in text and "https://" not in text
        assert "src=\"/" not in text and "<script src" not in text


def test_pages_work_in_headless_chromium(tmp_path, browser_page, download_export):
    gallery, review = _pages(tmp_path)
    page = browser_page
    page.goto(gallery.as_uri())
    assert page.locator(".card").count() == 3
    # cluster 0 discard, cluster 1 keep (marking moves on), then back to 0 and forward again
    exported = download_export(page, ["d", "k", "ArrowLeft", "ArrowLeft", "ArrowRight"], tmp_path / "clusters.json")
    assert page.locator(".card.discard").count() == 1 and page.locator(".card.keep").count() == 1
    assert page.locator("#progress").inner_text() == "2 / 3 decided"
    log = tmp_path / "cluster_log.jsonl"
    assert import_cluster_decisions(exported, CLUSTERING, log) == 2
    latest = read_decision_log(log, "clustering_id", CLUSTERING["clustering_id"], "cluster")
    assert {c: r["decision"] for c, r in latest.items()} == {0: "discard", 1: "keep"}
    page.reload()  # marks survive a reload
    assert page.locator(".card.discard").count() == 1

    page.goto(review.as_uri())
    page.keyboard.press("Shift+Digit1")  # first image: a reason, staying on the card for a second one
    assert page.locator(".card.current").get_attribute("data-key") == "4"
    page.keyboard.press("t")
    page.keyboard.type("name on the back")
    page.keyboard.press("Escape")
    page.keyboard.press("3")  # its second reason: a reason key moves on, like the gallery's k / d / m
    assert page.locator(".card.current").get_attribute("data-key") == "5"
    exported = download_export(page, ["a"], tmp_path / "review.json")
    assert page.locator("#exportbox").input_value().startswith("{")
    review_log = tmp_path / "review_log.jsonl"
    assert import_review_decisions(exported, "r1", {4, 5, 6}, review_log) == 2
    latest = read_decision_log(review_log, "review_id", "r1", "index")
    assert latest[4]["decision"] == "exclude"
    assert latest[4]["reasons"] == ["not_freehand", "personal_information"]
    assert latest[4]["note"] == "name on the back"
    assert latest[5]["decision"] == "keep" and 6 not in latest
    assert page.errors == []


def test_image_page_round_trip_and_mixed_cluster_decisions(tmp_path, browser_page):
    from filtering.review_html import import_image_decisions, write_image_page

    uri = thumbnail_data_uri(np.full((20, 20, 3), 200, np.uint8), 16)
    page = write_image_page(tmp_path / "images.html", "page0000aaaabbbb",
                            [{"row": 4, "caption": "row 4 · cluster 1 (discarded) · in-domain score 0.93 <b>", "uri": uri},
                             {"row": 9, "caption": "row 9 · cluster 2 (kept) · in-domain score 0.07", "uri": uri}])
    text = page.read_text()
    assert "in-domain score 0.93 &lt;b&gt;" in text and "<b>" not in text.split("in-domain score 0.93")[1][:10]
    browser_page.goto(page.as_uri())
    assert browser_page.locator(".card").count() == 2
    export = tmp_path / "image_export.json"
    export.write_text(json.dumps({"kind": "image_decisions", "run_id": "page0000aaaabbbb", "batch": 0,
                                  "decisions": [{"row": 4, "decision": "keep"}, {"row": 9, "decision": "discard"}]}))
    log = tmp_path / "images.jsonl"
    assert import_image_decisions(export, "page0000aaaabbbb", {4, 9}, log) == 2
    latest = read_decision_log(log, "page_id", "page0000aaaabbbb", "row")
    assert {r: d["decision"] for r, d in latest.items()} == {4: "keep", 9: "discard"}
    mixed = cluster_export(tmp_path, CLUSTERING["clustering_id"], [{"cluster": 2, "decision": "mixed"}], "m.json")
    assert import_cluster_decisions(mixed, CLUSTERING, tmp_path / "clusters.jsonl") == 1


def test_image_page_shows_its_budget_and_what_it_left_unshown(tmp_path, browser_page):
    from filtering.review_html import write_image_page

    uri = thumbnail_data_uri(np.full((20, 20, 3), 200, np.uint8), 16)
    items = [{"row": r, "caption": f"row {r} · cluster 0 (mixed) · in-domain score 0.40", "uri": uri} for r in (3, 8)]
    budget = {"shown": 2, "candidates": 9, "max_count": 2, "max_fraction": 0.15, "num_rows": 12,
              "not_shown": {"rescue_candidates": 1, "mixed": 6, "stray_candidates": 0}}
    page = write_image_page(tmp_path / "images.html", "page0000aaaabbbb", items, budget=budget)
    browser_page.goto(page.as_uri())
    text = browser_page.locator("#budget").inner_text()
    assert text.startswith("This page shows 2 of the 9 images to decide one by one: its budget is 2 images, 15% "
                           "of the 12 uploads (image_review.max_fraction).")
    assert ("Not shown: 7 (1 likely drawings of discarded clusters, which stay discarded; 6 members of mixed "
            "clusters, which stay kept)") in text
    floored = write_image_page(tmp_path / "floor.html", "page0000aaaabbbb", items,
                               budget={**budget, "max_count": 200, "min_count": 200})
    browser_page.goto(floored.as_uri())
    assert browser_page.locator("#budget").inner_text().startswith(
        "This page shows 2 of the 9 images to decide one by one: its budget is 200 images, at least 200 "
        "(image_review.min_count).")
    browser_page.goto(page.as_uri())
    # the image page's keys move on like the gallery's: k on the first card, then the second is current
    browser_page.keyboard.press("k")
    assert browser_page.locator(".card.current").get_attribute("data-key") == "8"
    within = write_image_page(tmp_path / "all.html", "page0000aaaabbbb", items, budget={**budget, "candidates": 2,
                                                                                      "not_shown": {}})
    browser_page.goto(within.as_uri())
    assert "Not shown" not in browser_page.locator("#budget").inner_text()
    assert browser_page.errors == []
