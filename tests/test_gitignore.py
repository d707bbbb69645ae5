""".gitignore hides what builds, installs and the commands' default outputs make, and nothing a source folder holds:
each folder rule is anchored to the one place it is meant for, except the few names that are never source
anywhere. (A bare ``output/`` once hid ``amateur_drawings/animate/output/``, so a landed split lacked its modules.)"""

import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: Folder names that are build or tool debris wherever they are.
ANYWHERE = {"__pycache__/", ".pytest_cache/", ".ipynb_checkpoints/", "*.egg-info/", ".venv/"}


def rules() -> list[str]:
    lines = (REPO / ".gitignore").read_text(encoding="utf-8").splitlines()
    return [line.strip() for line in lines if line.strip() and not line.lstrip().startswith("#")]


def test_every_folder_rule_is_anchored_or_debris_anywhere():
    loose = [rule for rule in rules() if rule.endswith("/") and not rule.startswith("/") and rule not in ANYWHERE]
    assert not loose, f"anchor these to the folder they are for (a leading /): {loose}"
    assert not [rule for rule in rules() if rule.startswith("!")], "a re-include means a rule hides too much"


def test_no_source_path_is_ignored():
    """Every tracked folder, and a new ``output/`` or ``build/`` module inside each, stays visible to git."""
    if not (REPO / ".git").exists():  # an unpacked archive: the rule check above still ran
        return
    tracked = subprocess.run(["git", "-C", str(REPO), "ls-files", "-z"], capture_output=True, check=True)
    folders = {str(Path(name).parent) for name in tracked.stdout.decode().split("\0") if name}
    probes = [f"{folder}/{new}/module.py" for folder in sorted(folders) if folder != "."
              for new in ("output", "outputs", "build", "runs", "models")]
    ignored = subprocess.run(["git", "-C", str(REPO), "check-ignore", "--no-index", "--stdin"],
                             input="\n".join(probes), capture_output=True, text=True)
    assert ignored.returncode in (0, 1), ignored.stderr
    assert not ignored.stdout.split(), ignored.stdout[:2000]
    hidden = subprocess.run(["git", "-C", str(REPO), "ls-files", "-ci", "--exclude-standard"], capture_output=True,
                            text=True, check=True)
    assert not hidden.stdout, f"tracked files the rules would hide: {hidden.stdout[:2000]}"
