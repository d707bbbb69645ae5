"""bench/bench_curation_scale.py's bookkeeping (not its timings): a cut call goes on at the first stage it had not
finished, the cut stage is marked, and other overrides start afresh."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
import bench_curation_scale as bench  # noqa: E402


class _Cut(Exception):
    pass


@pytest.fixture
def fake_stages(tmp_path, monkeypatch):
    """Stages that only record that they ran (and can be told to be cut)."""
    ran, cut_at = [], []
    monkeypatch.setattr(bench, "stream_of", lambda size, seed: (tmp_path / "stream", None))

    def child(name, stream, work, extra, root=bench.ROOT):
        if cut_at and name == cut_at[0]:
            cut_at.clear()
            raise _Cut(name)
        ran.append(name)
        return {"stage": name, "wall_s": 1.0, "cpu_s": 2.0, "peak_rss_mb": 900.0, "process_cpu_s": 3.0,
                "facts": {}}

    monkeypatch.setattr(bench, "_child", child)
    return ran, cut_at


def test_a_cut_run_resumes_at_its_first_unfinished_stage(tmp_path, fake_stages):
    ran, cut_at = fake_stages
    work = tmp_path / "work"
    cut_at.append("candidate search")
    with pytest.raises(_Cut):
        bench.run_size(100, 11, ["embed.steps=0"], work, resume=True)
    before = bench.STAGES[:bench.STAGES.index("candidate search")]
    assert ran == ["imports only", *before]
    ran.clear()
    run = bench.run_size(100, 11, ["embed.steps=0"], work, resume=True)
    assert ran == list(bench.STAGES[len(before):])  # the finished stages are not run again
    assert [s["stage"] for s in run["stages"]] == list(bench.STAGES)
    assert [s["stage"] for s in run["stages"] if s["resumed"]] == ["candidate search"]
    verify = bench._stage(run, "pair verification")
    assert verify["cpu_s"] == 0.0  # stage_dedup's repeated candidate search is taken off


def test_other_overrides_or_no_resume_start_afresh(tmp_path, fake_stages):
    ran, _ = fake_stages
    work = tmp_path / "work"
    bench.run_size(100, 11, ["embed.steps=0"], work, resume=True)
    (work / "left_over").write_text("x")
    ran.clear()
    bench.run_size(100, 11, ["embed.steps=2"], work, resume=True)
    assert ran == ["imports only", *bench.STAGES] and not (work / "left_over").exists()
    ran.clear()
    bench.run_size(100, 11, ["embed.steps=2"], work, resume=False)
    assert ran == ["imports only", *bench.STAGES]


def test_a_baseline_checkout_runs_the_stages_its_script_knows(tmp_path, fake_stages):
    ran, _ = fake_stages
    base = tmp_path / "base"
    (base / "bench").mkdir(parents=True)
    script = Path(bench.__file__).read_text().replace('"embedding training", ', "")
    (base / "bench" / Path(bench.__file__).name).write_text(script)
    run = bench.run_size(100, 11, [], tmp_path / "work_base", resume=False, root=base)
    assert "embedding training" not in ran and [s["stage"] for s in run["stages"]] == list(bench.STAGES[1:])


def test_search_curves_of_two_calls_merge_by_size_and_plan():
    ivf = {"method": "ivf", "lists": 10, "probes": 64, "pca_dims": 128, "rerank": 8}
    earlier = [{"size": 30000, "exact": {"cpu_s": 1}, "approximate": [{**ivf, "recall_of_exact": 0.99}]},
               {"size": 100000, "exact": {"cpu_s": 2}, "approximate": [{**ivf, "recall_of_exact": 0.98}]}]
    later = [{"size": 100000, "exact": {"cpu_s": 3}, "approximate": [{**ivf, "probes": 128, "recall_of_exact": 0.995},
                                                                     {**ivf, "recall_of_exact": 0.985}]}]
    merged = bench.merge_curves(earlier, later)
    assert [row["size"] for row in merged] == [30000, 100000] and merged[0] == earlier[0]
    assert merged[1]["exact"] == {"cpu_s": 3}
    assert sorted((p["probes"], p["recall_of_exact"]) for p in merged[1]["approximate"]) == [(64, 0.985), (128, 0.995)]
