"""Issue 21, lost data: ``kill -9`` during ``annotate CHAR_DIR`` after ``texture.png`` was replaced but before
``char_cfg.yaml`` left a character folder that no longer loaded ("image is 1514x1806 but char_cfg.yaml says
width=1524"). A save is one transaction now: the editor's save is killed at every step it takes (each rename,
fsync and unlink, counted in a subprocess), and after each kill the folder loads as the old character or as the
new one, with the edits record to match."""

from __future__ import annotations

import json
import shutil

from amateur_drawings.animate.character import load_character
from amateur_drawings.sample_data import CHARACTERS_DIR
from isolated_run import run_isolated

SAVE = """
import os, signal, sys
from amateur_drawings.annotate import open_source

source = open_source("char")
item = source.item("character")
figure = item["figures"][0]
figure["bbox"] = [10, 10, item["width"] - 20, item["height"] - 20]
step, count = int(sys.argv[1]), [0]

def counted(real):
    def call(*args, **kwargs):
        count[0] += 1
        if count[0] == step:
            os.kill(os.getpid(), signal.SIGKILL)
        return real(*args, **kwargs)
    return call

os.replace, os.fsync, os.unlink, os.rename = (counted(f) for f in (os.replace, os.fsync, os.unlink, os.rename))
source.save("character", item["revision"], [figure])
print("saved after", count[0], "steps")
"""


def test_a_character_save_killed_at_any_step_leaves_the_old_or_the_new_character(tmp_path):
    original = load_character(CHARACTERS_DIR / "char2")
    old_size, new_size = (original.width, original.height), (original.width - 20, original.height - 20)
    outcomes = []
    for step in range(1, 60):
        work = tmp_path / f"step{step}"
        shutil.copytree(CHARACTERS_DIR / "char2", work / "char")
        result = run_isolated(["-c", SAVE, str(step)], work)
        finished = "saved after" in result.stdout
        assert finished or result.returncode == -9, result.stderr[-3000:]
        character = load_character(work / "char")  # raises on a torn folder
        size = (character.width, character.height)
        assert size in (old_size, new_size), (step, size)
        edits = work / "char" / "annotate_edits.json"
        assert edits.is_file() == (size == new_size), step
        if size == new_size:
            assert json.loads(edits.read_text())["edits"]["bbox"] is True
        outcomes.append(size == new_size)
        if finished:
            break
    assert finished, "the save never finished within 60 steps"
    assert outcomes[-1] and not outcomes[0], outcomes  # killed early: old; finished: new
    leftovers = [p.name for p in (tmp_path / f"step{step}" / "char").iterdir() if p.name.startswith(".")]
    assert leftovers == [], leftovers
