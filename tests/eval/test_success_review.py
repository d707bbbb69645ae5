"""The human review of an eval success folder: the page in a real headless Chromium, the export, the import, the
agreement (accuracy, Cohen's kappa cross-checked against scikit-learn)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from amateur_drawings.cli.main import main
from amateur_drawings.review import DecisionError
from eval.review import agreement, cohen_kappa, import_review, write_review_page
from eval.success.run import evaluate_run


@pytest.fixture(scope="module")
def eval_dir(tmp_path_factory):
    from amateur_drawings.synth import SynthConfig, write_dataset

    root = tmp_path_factory.mktemp("review")
    config = SynthConfig.model_validate({"photo": {"image_long_side_px": 128}})
    annotations = write_dataset(root / "data", 4, seed=5, config=config, progress=False)
    evaluate_run(root / "eval", annotations, root / "data" / "images", detector="gt-mask28", pose="gt")
    return root / "eval"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kappa_matches_scikit_learn(seed):
    from sklearn.metrics import cohen_kappa_score

    rng = np.random.default_rng(seed)
    first = rng.random(40) < 0.6
    second = np.where(rng.random(40) < 0.7, first, ~first)
    assert cohen_kappa(first, second) == pytest.approx(cohen_kappa_score(first, second))
    labels_a, labels_b = rng.integers(0, 3, 30), rng.integers(0, 3, 30)
    assert cohen_kappa(labels_a, labels_b) == pytest.approx(cohen_kappa_score(labels_a, labels_b))


def test_kappa_by_hand_and_when_undefined():
    # 4 agree (2 pass, 2 fail), 1 disagrees: p_o = 0.8, p_e = 0.6*0.4 + 0.4*0.6 = 0.48 -> (0.8-0.48)/0.52
    human = [True, True, False, False, True]
    auto = [True, True, False, False, False]
    assert cohen_kappa(human, auto) == pytest.approx(0.32 / 0.52)
    assert cohen_kappa([True, True], [True, True]) is None  # one label throughout: kappa undefined
    assert cohen_kappa([], []) is None
    result = agreement({1: {"detection": True, "segmentation": False, "pose": True}},
                       {1: {"detection": True, "segmentation": True, "pose": True}})
    assert result["stages"]["segmentation"]["accuracy"] == 0.0
    assert result["stages"]["segmentation"]["human_fail_auto_pass"] == 1
    assert result["stages"]["all"]["human_success_rate"] == 0.0


def test_review_round_trip_in_headless_chromium(eval_dir, tmp_path, browser_page, download_export, capsys):
    records = [json.loads(line) for line in (eval_dir / "records.jsonl").read_text().splitlines()]
    assert len(records) >= 3
    page_path = write_review_page(eval_dir, tmp_path / "review.html")
    text = page_path.read_text()
    assert "http://" not in text and "https://" not in text and "<script src" not in text
    page = browser_page
    page.goto(page_path.as_uri())
    assert page.locator(".card").count() == len(records)
    assert page.locator(".card img").count() >= len(records)  # overlay (and crop) images are inline
    # card 0: all pass; card 1: segmentation fails; card 2: detection and pose fail
    exported = download_export(page, ["a", "2", "a", "1", "3", "a"], tmp_path / "export.json")
    assert page.locator("#progress").inner_text() == f"3 / {len(records)} decided"
    assert page.errors == []

    result = import_review(eval_dir, exported)
    assert result["appended"] == 3
    human = [{"detection": True, "segmentation": True, "pose": True},
             {"detection": True, "segmentation": False, "pose": True},
             {"detection": False, "segmentation": True, "pose": False}]
    auto = [{"detection": r["detection"]["success"], "segmentation": r["segmentation"]["selector"]["success"],
             "pose": r["pose"]["success"]} for r in records[:3]]
    stages = result["agreement"]["stages"]
    assert result["agreement"]["figures"] == 3
    for stage in ("detection", "segmentation", "pose"):
        h = [x[stage] for x in human]
        a = [x[stage] for x in auto]
        assert stages[stage]["human_success_rate"] == pytest.approx(np.mean(h))
        assert stages[stage]["auto_success_rate"] == pytest.approx(np.mean(a))
        assert stages[stage]["accuracy"] == pytest.approx(np.mean(np.equal(h, a)))
        assert stages[stage]["kappa"] == (cohen_kappa(h, a))
    assert stages["all"]["human_success_rate"] == pytest.approx(1 / 3)
    csv_lines = result["files"]["csv"].read_text().splitlines()
    assert csv_lines[0].startswith("annotation_id,image_id,human_detection") and len(csv_lines) == 4
    saved = json.loads((eval_dir / "review_agreement_selector.json").read_text())
    assert saved["stages"]["segmentation"]["figures"] == 3

    # Importing twice appends nothing; the CLI prints the agreement.
    assert main(["eval", "review-import", str(eval_dir), str(exported)]) == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert printed["appended"] == 0 and printed["figures"] == 3
    # A page of another segmentation choice, or another evaluation, is refused.
    with pytest.raises(DecisionError, match="not for '.*:image_processing'"):
        import_review(eval_dir, exported, segmentation="image_processing")
    other = json.loads(exported.read_text())
    other["run_id"] = "0123456789abcdef:selector"
    (tmp_path / "other.json").write_text(json.dumps(other))
    assert main(["eval", "review-import", str(eval_dir), str(tmp_path / "other.json")]) != 0
    assert "cannot be applied to another run" in capsys.readouterr().err


def test_review_cli_and_bad_folder(eval_dir, tmp_path, capsys):
    assert main(["eval", "review", str(eval_dir), "--out", str(tmp_path / "p.html"), "--limit", "2",
                 "--segmentation", "image_processing"]) == 0
    assert (tmp_path / "p.html").read_text().count('class="card"') == 2
    assert main(["eval", "review", str(tmp_path / "nothing")]) != 0
    err = capsys.readouterr().err
    assert "evaluation.json: not found" in err and "Traceback" not in err
