"""The shared review page: stage marks in a real browser, imports that refuse other runs and never duplicate."""

import json

import numpy as np
import pytest

from amateur_drawings.review import (Card, Choice, DecisionError, PageSpec, choice_checker, import_decisions,
                                     read_decision_log, thumbnail_data_uri, write_review_page)

STAGES = (Choice("1", "detection"), Choice("2", "segmentation"), Choice("3", "pose"))


def stage_spec(run_id="eval1"):
    return PageSpec(kind="success", run_id=run_id, key_name="image_id", stages=STAGES, note=True)


def stage_check():
    return choice_checker("image_id", {10, 11, 12}, ("pass", "fail"), "an image of this evaluation",
                          stages=[s.name for s in STAGES])


def import_stage(path, log, run_id="eval1"):
    return import_decisions(path, kind="success", run_id=run_id, what="evaluation", id_field="evaluation_id",
                            key_name="image_id", check=stage_check(), log_path=log)


def test_keys_used_twice_or_reserved_are_refused():
    with pytest.raises(ValueError, match=r"\['1'\]"):
        PageSpec(kind="x", run_id="r", key_name="k", decisions=(Choice("1", "keep"),), stages=STAGES)
    with pytest.raises(ValueError, match=r"\['e'\]"):
        PageSpec(kind="x", run_id="r", key_name="k", decisions=(Choice("e", "keep"),))


def test_reimporting_the_same_export_appends_nothing(tmp_path):
    export = tmp_path / "export.json"
    export.write_text(json.dumps({"kind": "success_decisions", "run_id": "eval1", "batch": 0, "reviewer": "r",
                                  "exported_at": "t", "decisions": [
                                      {"image_id": 10, "decision": "fail", "note": "",
                                       "stages": {"detection": "pass", "segmentation": "fail", "pose": "pass"}}]}))
    log = tmp_path / "log.jsonl"
    assert import_stage(export, log) == 1
    assert import_stage(export, log) == 0
    assert len(log.read_text().splitlines()) == 1
    assert read_decision_log(log, "evaluation_id", "eval1", "image_id")[10]["stages"]["segmentation"] == "fail"
    with pytest.raises(DecisionError, match="made for evaluation 'eval1', not for 'eval2'"):
        import_stage(export, log, run_id="eval2")


@pytest.mark.parametrize("decision, message", [
    ({"image_id": 99, "decision": "pass", "stages": {}}, r"decisions\[0\].image_id = 99"),
    ({"image_id": 10, "decision": "maybe", "stages": {}}, r"decisions\[0\].decision = 'maybe'"),
    ({"image_id": 10, "decision": "pass", "stages": {"detection": "pass"}}, r"decisions\[0\].stages"),
])
def test_bad_decisions_name_the_file_and_the_field(tmp_path, decision, message):
    export = tmp_path / "bad.json"
    export.write_text(json.dumps({"kind": "success_decisions", "run_id": "eval1", "decisions": [decision]}))
    with pytest.raises(DecisionError, match=message) as info:
        import_stage(export, tmp_path / "log.jsonl")
    assert str(export) in str(info.value)
    assert not (tmp_path / "log.jsonl").exists()


def test_unreadable_export_is_a_clear_error(tmp_path):
    export = tmp_path / "broken.json"
    export.write_text("{not json")
    with pytest.raises(DecisionError, match="broken.json: cannot read decisions"):
        import_stage(export, tmp_path / "log.jsonl")


def test_stage_marks_in_headless_chromium(tmp_path, browser_page, download_export):
    uri = thumbnail_data_uri(np.full((40, 30, 3), 120, np.uint8), 32)
    cards = [Card(i, f"image {i}", f'<img src="{uri}" alt="image {i}">', {"auto": "pass"}) for i in (10, 11, 12)]
    page_path = write_review_page(tmp_path / "success.html", "Success review", stage_spec(), cards)
    text = page_path.read_text()
    assert "http://" not in text and "https://" not in text and "<script src" not in text
    page = browser_page
    page.goto(page_path.as_uri())
    assert page.locator(".card").count() == 3
    # image 10: all pass; image 11: segmentation fails, the rest pass; image 12: only detection marked (undecided)
    exported = download_export(page, ["a", "2", "a", "1"], tmp_path / "export.json")
    assert page.locator(".card.pass").count() == 1 and page.locator(".card.fail").count() == 1
    assert page.locator("#progress").inner_text() == "2 / 3 decided"
    assert page.locator(".card").nth(1).locator(".stage.fail").inner_text().startswith("2 segmentation")
    log = tmp_path / "log.jsonl"
    assert import_stage(exported, log) == 2
    latest = read_decision_log(log, "evaluation_id", "eval1", "image_id")
    assert latest[10]["decision"] == "pass" and set(latest[10]["stages"].values()) == {"pass"}
    assert latest[11]["stages"] == {"detection": "pass", "segmentation": "fail", "pose": "pass"}
    assert 12 not in latest
    page.locator(".card").nth(1).locator(".stage").nth(1).click()  # clicking toggles too: segmentation passes now
    assert page.locator(".card.pass").count() == 2
    page.reload()
    assert page.locator(".card.pass").count() == 2
    assert page.errors == []
