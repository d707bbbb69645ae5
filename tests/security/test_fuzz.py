"""Issue 21, fuzzing: every parser of untrusted files under hypothesis (``bench/fuzz_parsers.py``), at a small
budget here (25 derandomised inputs per target; the long runs use ``--minutes``): each input gives a valid result
or an error of the toolkit's family, within a 2 GiB address space and 20 s an input, in a subprocess (a crash fails
this test, not the run)."""

from __future__ import annotations

from pathlib import Path

from isolated_run import run_isolated

REPO = Path(__file__).resolve().parents[2]


def test_every_parser_survives_its_fuzzer(tmp_path):
    result = run_isolated([str(REPO / "bench" / "fuzz_parsers.py"), "--target", "all", "--examples", "25", "--seed",
                           "0", "--memory-gib", "2"], tmp_path, timeout_s=600, memory_bytes=4 * 2 ** 30)
    assert result.returncode == 0, (result.stdout[-4000:], result.stderr[-4000:])
    for name in ("cvat", "labelstudio", "coco", "bvh", "yaml", "char_cfg", "mask_runs", "save_body",
                 "onnx_metadata"):
        assert f"{name}: " in result.stdout and "inputs in" in result.stdout, result.stdout
