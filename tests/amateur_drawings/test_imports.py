"""The core imports without torch (the animation path and the CLI's start-up depend on it), and its modules live in
folders that name what they are."""

import subprocess
import sys
from pathlib import Path

CORE = [
    "amateur_drawings", "amateur_drawings.coco", "amateur_drawings.images.load", "amateur_drawings.images.frames",
    "amateur_drawings.images.files", "amateur_drawings.segment.image_processing", "amateur_drawings.synth",
    "amateur_drawings.dataset_tools.splits", "amateur_drawings.dataset_tools.stats",
    "amateur_drawings.dataset_tools.proportions", "amateur_drawings.dataset_tools.character_coco",
    "amateur_drawings.dataset_tools.clean_pool", "amateur_drawings.dataset_tools.quickstart",
    "amateur_drawings.segment.selector", "amateur_drawings.viz.overlays", "amateur_drawings.viz.plots",
    "amateur_drawings.viz.webpage", "amateur_drawings.util.fileio", "amateur_drawings.util.progress",
    "amateur_drawings.inference.metadata", "amateur_drawings.config", "amateur_drawings.datasets",
    "amateur_drawings.datasets.heatmaps", "amateur_drawings.review", "amateur_drawings.inference",
    "amateur_drawings.cli.main",
]


def test_core_modules_do_not_import_torch():
    code = "import importlib, sys\n" + "".join(f"importlib.import_module({m!r})\n" for m in CORE)
    code += "assert 'torch' not in sys.modules, sorted(m for m in sys.modules if m.startswith('torch'))[:5]\n"
    completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr


def test_core_does_not_import_the_other_packages():
    code = "import importlib, sys\n" + "".join(f"importlib.import_module({m!r})\n" for m in CORE[:-1])
    code += "bad = [m for m in sys.modules if m.split('.')[0] in ('training', 'eval', 'filtering')]\nassert not bad, bad\n"
    completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr


def test_the_core_root_holds_only_the_package_face_and_the_errors():
    root = Path(__file__).resolve().parents[2] / "amateur_drawings"
    loose = sorted(path.name for path in root.glob("*.py") if path.name not in ("__init__.py", "errors.py"))
    assert not loose, f"modules at the root of amateur_drawings/ (give each a folder that names it): {loose}"
