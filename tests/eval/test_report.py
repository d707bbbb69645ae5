"""The reproduction report: tables beside the paper's, the figure, breakdowns and failure galleries, from disk."""

import json

import pytest

from amateur_drawings.cli.main import main
from amateur_drawings.coco.evaluation import EvaluationError
from eval.report import build_report
from eval.success.run import evaluate_run
from training.sweep_layout import RunLayout
from training.train_log import plot_loss_curves


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """A sweep folder with Table 1 results for two sizes and an `eval success` run per size."""
    from amateur_drawings.synth import SynthConfig, write_dataset

    root = tmp_path_factory.mktemp("report")
    config = SynthConfig.model_validate({"photo": {"image_long_side_px": 128}})
    annotations = write_dataset(root / "data", 6, seed=5, config=config, progress=False)
    sweep_dir = root / "sweep"
    for size, value in ((2, 0.1), (4, 0.3)):
        for task, metrics in (("detector", {"bbox_mAP": value, "segm_mAP": value / 2}),
                              ("pose", {"keypoints_mAP": value})):
            run_dir = sweep_dir / task / f"size_{size}" / "seed_0"
            run_dir.mkdir(parents=True)
            (run_dir / "results.json").write_text(json.dumps({"best_metrics": metrics}))
            if task == "detector":  # what the trainer draws from its train_log.jsonl
                rows = [{"iteration": i, "epoch": 0, "lr": 0.01, "loss": 2.0 / i, "loss_mask": 1.0 / i}
                        for i in range(1, 30)]
                plot_loss_curves(rows, RunLayout(run_dir).loss_curves)
        evaluate_run(sweep_dir / "success" / f"size_{size}" / "seed_0", annotations, root / "data" / "images",
                     detector="gt-mask28", pose="gt")
    return sweep_dir


def test_report_has_both_tables_the_paper_numbers_breakdowns_and_galleries(sweep, tmp_path, capsys):
    out = tmp_path / "report" / "REPORT.html"
    assert main(["report", str(sweep), "--out", str(out)]) == 0
    assert "report:" in capsys.readouterr().out
    text = out.read_text()
    markdown_text = out.with_suffix(".md").read_text()
    for heading in ("Table 1: mAP by training-set size", "Table 2: animation-ready predictions",
                    "Success by failure reason", "Success by synthetic attribute", "Failures per stage"):
        assert heading in text and heading in markdown_text
    assert "paper (real data)" in text and "<table>" in text
    assert "0.300" in markdown_text  # our bbox mAP of the size-4 runs
    assert (out.parent / "REPORT_files" / "figure.png").is_file()
    assert 'src="REPORT_files/figure.png"' in text
    galleries = sorted(p.name for p in (out.parent / "REPORT_files").glob("failures_*.png"))
    assert galleries  # the 28x28-grid masks fail somewhere: drawn, with their reasons
    assert all(f"REPORT_files/{name}" in text for name in galleries)
    curves = sorted(p.name for p in (out.parent / "REPORT_files").glob("loss_curves_*.png"))
    assert curves == ["loss_curves_detector_size_2_seed_0.png", "loss_curves_detector_size_4_seed_0.png"]
    assert "Training loss curves" in markdown_text and all(f'src="REPORT_files/{name}"' in text for name in curves)
    assert "http://" not in text and "https://" not in text


def test_a_sweep_without_success_runs_says_what_to_run(tmp_path):
    sweep_dir = tmp_path / "sweep"
    (sweep_dir / "detector" / "size_2" / "seed_0").mkdir(parents=True)
    (sweep_dir / "detector" / "size_2" / "seed_0" / "results.json").write_text(
        json.dumps({"best_metrics": {"bbox_mAP": 0.2, "segm_mAP": 0.1}}))
    paths = build_report(sweep_dir, tmp_path / "r.html")
    assert "eval success-sweep" in paths["markdown"].read_text()
    assert "No run of this sweep wrote `loss_curves.png`" in paths["markdown"].read_text()
    with pytest.raises(EvaluationError, match="sweep directory not found"):
        build_report(tmp_path / "nowhere", tmp_path / "x.html")
    with pytest.raises(EvaluationError, match=r"r.md: the report is an .html file"):
        build_report(sweep_dir, tmp_path / "r.md")
