"""A plain (non-editable) ``pip install .`` finds its own configs and data: installed into a scratch folder, the
quickstart's data steps and the shipped configs work from a folder that has no ``configs/`` beside it."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from c_build import can_build_extensions


REPO = Path(__file__).resolve().parents[1]


#: What a source distribution of the project holds: the packages, the shipped configs and the project files
#: (setup.py: the optional C extension, built by the install where a compiler is found).
SOURCE = ("pyproject.toml", "setup.py", "README.md", "amateur_drawings", "training", "eval", "filtering", "configs")


def _source_copy(destination: Path) -> Path:
    """The project's source (no tests, notebooks, benches or build leftovers), links kept as links."""
    leftovers = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "*.so")  # the build's own, not ours
    for name in SOURCE:
        source, target = REPO / name, destination / name
        target.parent.mkdir(parents=True, exist_ok=True)
        if source.is_dir():
            shutil.copytree(source, target, symlinks=True, ignore=leftovers)
        else:
            shutil.copy2(source, target)
    return destination


def test_a_plain_install_runs_the_quickstart_data_steps_and_finds_its_configs_from_another_folder(tmp_path):
    source = _source_copy(tmp_path / "source")
    target = tmp_path / "installed"
    install = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--quiet",
                              "--target", str(target), str(source)], capture_output=True, text=True)
    assert install.returncode == 0, install.stderr[-3000:]
    shipped = target / "amateur_drawings" / "_configs"
    assert (shipped / "eval" / "success.yaml").is_file() and not shipped.is_symlink()
    assert (target / "amateur_drawings" / "sample_data" / "characters" / "char1" / "char_cfg.yaml").is_file()

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(target), "OMP_NUM_THREADS": "1"}
    check = ("import amateur_drawings, training.sweep\n"
             "from amateur_drawings.cli.evaluate import DEFAULT_CRITERIA\n"
             "from amateur_drawings.config import load_config\n"
             "from training.sweep import SweepConfig, resolve_config_path\n"
             f"root = {str(target)!r}\n"
             "assert amateur_drawings.__file__.startswith(root), amateur_drawings.__file__\n"
             "assert str(DEFAULT_CRITERIA).startswith(root) and DEFAULT_CRITERIA.is_file()\n"
             "sweep = load_config('configs/sweep/quickstart.yaml', SweepConfig).model\n"
             "for task in sweep.tasks.values():\n"
             "    path = resolve_config_path(task.config)\n"
             "    assert str(path).startswith(root) and path.is_file(), path\n"
             "from amateur_drawings.animate.native import native\n"
             f"if {can_build_extensions()}:\n"
             "    assert native is not None and native.__file__.startswith(root), native\n")
    completed = subprocess.run([sys.executable, "-c", check], cwd=elsewhere, env=env, capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr[-3000:]

    script = target / "bin" / "amateur-drawings"
    command = [str(script)] if script.is_file() else [sys.executable, "-m", "amateur_drawings.cli.main"]
    run = subprocess.run([*command, "quickstart", "--data-only", "--num", "6", "--workers", "1", "--out", "qs",
                          "--set", "synth.photo.image_long_side_px=96", "splits.val_size=2", "splits.pool_size=4",
                          "splits.train_sizes=[2]", "gallery.num=2"],
                         cwd=elsewhere, env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-3000:]
    assert (elsewhere / "qs" / "data" / "annotations.json").is_file()
    assert (elsewhere / "qs" / "splits" / "index.json").is_file() and (elsewhere / "qs" / "gallery.png").is_file()
