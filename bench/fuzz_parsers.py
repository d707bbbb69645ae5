"""Property-based fuzzing (hypothesis) of every parser of untrusted files, under a memory limit.

Targets: CVAT XML, Label Studio JSON, COCO, BVH, YAML configs (the one loader), char_cfg.yaml (a whole character
folder), mask runs (the editor's and CVAT's run lengths, Label Studio's brush RLE), the editor's save body (a
character folder's save) and ONNX model metadata (the predictors' checks of it). Each input is made by mutating a
valid one (attribute values, JSON values, BVH tokens, YAML anchors and aliases replaced by hostile values: huge,
negative, NaN, wrong types, missing) or drawn from scratch, and each must give a valid result or an error of the
toolkit's family (``AmateurDrawingsError``): any other exception, a crash of the process, an input that takes longer
than ``--input-timeout-s`` of CPU time or an allocation beyond ``--memory-gib`` (``RLIMIT_AS``: numpy's MemoryError) fails.
``--seed`` derandomises the run (the same inputs every time: what the test suite runs).

    python bench/fuzz_parsers.py --target cvat --minutes 10        # the long run
    python bench/fuzz_parsers.py --target all --examples 50        # what the test suite runs, per target

Prints, per target, the inputs tried, the time, the errors of the family seen and the machine load. A failure
prints the input (hypothesis shrinks it) and exits with status 1; a crash of the process (a segfault) names the
target it was fuzzing (``fuzzing NAME`` is printed before each).
"""

from __future__ import annotations

import argparse
import copy
import io
import json
import math
import os
import resource
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from amateur_drawings.errors import AmateurDrawingsError  # noqa: E402

#: Values a hostile file puts where a number, a name or a list belongs.
HOSTILE = [None, True, False, 0, -1, 1, -3, 2, 7, 65535, 65536, 70000, 100000, 2 ** 31, 2 ** 32, 2 ** 62, 2 ** 63,
           2 ** 64 + 4, -(2 ** 63), 10 ** 30, 0.5, -0.0, 1e-9, 1e308, -1e308, 5e-324, math.nan, math.inf, -math.inf,
           "", "a", "1", "nan", "-5", "\n", "../x", "/etc/passwd", "\u2028", [], {}, [0], [1, 2], [[0]], {"a": 1},
           [None], ["a"], [0, 0, 0], [2 ** 62] * 4]
HOSTILE_TEXT = ["", "0", "-3", "-1", "1e9", "1e308", "99999999999999999999", "nan", "inf", "-inf", "abc", "1,2",
                "0x10", "1e-9", "65536", "100000", "2147483648", " ", ";", ",", "\n", "&#10;", "&lt;"]


def json_values(max_leaves: int = 6) -> st.SearchStrategy:
    leaves = st.one_of(st.sampled_from(HOSTILE), st.integers(), st.floats(allow_nan=True, allow_infinity=True),
                       st.text(max_size=8))
    return st.recursive(leaves, lambda children: st.lists(children, max_size=4)
                        | st.dictionaries(st.text(max_size=6), children, max_size=4), max_leaves=max_leaves)


def _paths(tree, prefix=()):
    """Every (container, key) of a JSON tree, depth first."""
    items = tree.items() if isinstance(tree, dict) else enumerate(tree) if isinstance(tree, list) else ()
    for key, value in list(items):
        yield tree, key
        yield from _paths(value, prefix + (key,))


def mutate_json(data: st.DataObject, tree, max_mutations: int = 4):
    """A copy of ``tree`` with a few values replaced by hostile ones, keys deleted or list items repeated."""
    tree = copy.deepcopy(tree)
    for _ in range(data.draw(st.integers(1, max_mutations), label="mutations")):
        paths = list(_paths(tree))
        if not paths:
            break
        container, key = paths[data.draw(st.integers(0, len(paths) - 1), label="where")]
        action = data.draw(st.sampled_from(["hostile", "value", "delete", "repeat"]), label="action")
        if action == "hostile":
            container[key] = copy.deepcopy(data.draw(st.sampled_from(HOSTILE), label="hostile"))
        elif action == "value":
            container[key] = data.draw(json_values(), label="value")
        elif action == "delete":
            del container[key]
        elif isinstance(container[key], list) and container[key]:
            container[key] = container[key] * data.draw(st.integers(2, 50), label="times")
    return tree


def mutate_tokens(data: st.DataObject, text: str, separator_chars: str = " \t\n") -> str:
    """``text`` with a few whitespace-separated tokens replaced, lines deleted or repeated."""
    import re

    pieces = re.split(f"([{re.escape(separator_chars)}]+)", text)
    for _ in range(data.draw(st.integers(1, 4), label="mutations")):
        tokens = [i for i, piece in enumerate(pieces) if piece and piece[0] not in separator_chars]
        if not tokens:
            break
        index = tokens[data.draw(st.integers(0, len(tokens) - 1), label="token")]
        action = data.draw(st.sampled_from(["hostile", "text", "delete", "repeat"]), label="action")
        if action == "hostile":
            pieces[index] = data.draw(st.sampled_from(HOSTILE_TEXT), label="hostile")
        elif action == "text":
            pieces[index] = data.draw(st.text(max_size=10), label="text")
        elif action == "delete":
            pieces[index] = ""
        else:
            pieces[index] = " ".join([pieces[index]] * data.draw(st.integers(2, 300), label="times"))
    return "".join(pieces)


# --- Seeds: one valid input of each kind, built here --------------------------------------------------------------

def seed_coco() -> dict:
    import numpy as np

    from amateur_drawings.coco.masks import mask_to_rle
    from amateur_drawings.coco.schema import category_dict

    mask = np.zeros((30, 40), bool)
    mask[5:20, 10:25] = True
    keypoints = []
    for k in range(17):
        keypoints += [10.0 + k, 5.0 + k, 2 if k % 3 else 1]
    return {"info": {}, "licenses": [], "categories": [category_dict()],
            "images": [{"id": 1, "file_name": "a.png", "width": 40, "height": 30},
                       {"id": 2, "file_name": "b.png", "width": 20, "height": 20}],
            "annotations": [
                {"id": 1, "image_id": 1, "category_id": 1, "bbox": [10, 5, 15, 15], "area": 225, "iscrowd": 0,
                 "segmentation": mask_to_rle(mask), "keypoints": keypoints, "num_keypoints": 17},
                {"id": 2, "image_id": 2, "category_id": 1, "bbox": [2, 2, 10, 10], "area": 50, "iscrowd": 0,
                 "segmentation": [[2, 2, 12, 2, 12, 12]]}]}


SEED_BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0.0 0.0 0.0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0.0 10.0 0.0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT Head
    {
      OFFSET 0.0 10.0 0.0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0.0 5.0 0.0
      }
    }
  }
  JOINT LeftFoot
  {
    OFFSET 2.0 -10.0 0.0
    CHANNELS 3 Zrotation Xrotation Yrotation
  }
}
MOTION
Frames: 3
Frame Time: 0.04
0 0 0 0 0 0 0 0 0 0 0 0 0 0 0
1 2 3 10 20 30 1 2 3 4 5 6 7 8 9
0 0 0 0 0 0 0 0 0 0 0 0 0 0 0
"""

SEED_YAML = """_delete_: false
input: {images_dir: images}
work_dir: work
embed: {steps: 10, batch_size: 4}
shared: &shared {a: 1, b: [1, 2, 3]}
use: *shared
list: [*shared, *shared]
"""


# --- Targets ---------------------------------------------------------------------------------------------------------

class Fixtures:
    """Files the targets need (a character folder, a fake ONNX backend), made once per process."""

    def __init__(self) -> None:
        import yaml

        from amateur_drawings.sample_data import CHARACTERS_DIR

        self.folder = Path(tempfile.mkdtemp(prefix="fuzz_parsers_"))
        shutil.copytree(CHARACTERS_DIR / "char2", self.folder / "char")
        #: The character's config as the targets mutate it (read once: every input starts from the same tree).
        self.char_cfg = yaml.safe_load((self.folder / "char" / "char_cfg.yaml").read_text())
        self.char_cfg_text = (self.folder / "char" / "char_cfg.yaml").read_bytes()

    def character(self) -> Path:
        return self.folder / "char"


FIXTURES: Fixtures | None = None


def target_cvat(data: st.DataObject) -> None:
    import re

    from amateur_drawings.annotate import cvat
    from amateur_drawings.coco import CocoDataset

    text = cvat.to_cvat_xml(CocoDataset.from_dict(seed_coco()))
    if data.draw(st.booleans(), label="drop side record"):
        text = re.sub(r"<coco>.*</coco>", "", text, flags=re.S)
    values = list(re.finditer(r'="([^"]*)"', text))
    for _ in range(data.draw(st.integers(1, 4), label="mutations")):
        match = values[data.draw(st.integers(0, len(values) - 1), label="attribute")]
        replacement = data.draw(st.one_of(st.sampled_from(HOSTILE_TEXT), st.text(alphabet="0123456789-,.e ;",
                                                                                  max_size=12)), label="value")
        text = text[:match.start(1)] + replacement.replace('"', "") + text[match.end(1):]
        values = list(re.finditer(r'="([^"]*)"', text))
    cvat.from_cvat_xml(text, "fuzz.xml")


def target_labelstudio(data: st.DataObject) -> None:
    from amateur_drawings.annotate import labelstudio
    from amateur_drawings.coco import CocoDataset

    tasks = labelstudio.to_label_studio(CocoDataset.from_dict(seed_coco()))
    if data.draw(st.booleans(), label="drop side record"):
        for task in tasks:
            task["data"].pop("coco")
    text = json.dumps(mutate_json(data, tasks), allow_nan=True).encode("utf-8")
    # The file as the bounded reader (util.fileio.read_json_file) meets it: cut short, nested, a huge number,
    # bytes that are not UTF-8.
    damage = data.draw(st.sampled_from(["none", "cut", "nest", "digits", "bytes"]), label="damage")
    at = data.draw(st.integers(0, len(text)), label="at")
    if damage == "cut":
        text = text[:at]
    elif damage == "nest":
        depth = data.draw(st.integers(1, 100_000), label="depth")
        text = text[:at] + b"[" * depth + b"1" + b"]" * depth + text[at:]
    elif damage == "digits":
        text = text[:at] + b"9" * data.draw(st.integers(1, 20_000), label="digits") + text[at:]
    elif damage == "bytes":
        text = text[:at] + data.draw(st.binary(min_size=1, max_size=8), label="bytes") + text[at:]
    path = FIXTURES.folder / "fuzz.json"
    path.write_bytes(text)
    labelstudio.read_label_studio(path)


def target_coco(data: st.DataObject) -> None:
    from amateur_drawings.coco import CocoDataset, save_coco

    coco = mutate_json(data, seed_coco())
    lenient = data.draw(st.booleans(), label="lenient")
    dataset = CocoDataset.from_dict(coco, lenient=lenient, source="fuzz.json")
    for row in range(dataset.num_annotations):
        annotation = dataset.annotation_at(row)
        image = dataset.image(annotation.image_id)
        annotation.mask(image.height, image.width)
    save_coco(dataset, FIXTURES.folder / "saved.json")


def target_bvh(data: st.DataObject) -> None:
    from amateur_drawings.animate.bvh import detect_units, detect_up_axis, load_bvh

    # The file as load_bvh meets it (read through the bounded reader): tokens mutated, then bytes that are not
    # UTF-8 spliced in or the file cut short.
    text = mutate_tokens(data, SEED_BVH).encode("utf-8")
    damage = data.draw(st.sampled_from(["none", "cut", "bytes"]), label="damage")
    at = data.draw(st.integers(0, len(text)), label="at")
    if damage == "cut":
        text = text[:at]
    elif damage == "bytes":
        text = text[:at] + data.draw(st.binary(min_size=1, max_size=8), label="bytes") + text[at:]
    path = FIXTURES.folder / "fuzz.bvh"
    path.write_bytes(text)
    motion = load_bvh(path)
    motion.world_positions()
    detect_up_axis(motion, warn=False)
    detect_units(motion, warn=False)


def target_yaml(data: st.DataObject) -> None:
    from amateur_drawings.config.loader import load_yaml_tree

    if data.draw(st.booleans(), label="from scratch"):
        text = data.draw(st.text(alphabet="&*[]{}:,-| \n!<>'\"#abx01._", max_size=300), label="text")
    else:
        text = mutate_tokens(data, SEED_YAML)
        depth = data.draw(st.integers(0, 12), label="alias levels")
        for level in range(depth):  # nested anchors, the shape of an alias bomb
            text += f"l{level + 1}: &l{level + 1} [" + ", ".join([f"*l{level}" if level else "*shared"] *
                                                                 data.draw(st.integers(1, 12), label="fan")) + "]\n"
    path = FIXTURES.folder / "config.yaml"
    path.write_text(text, encoding="utf-8")
    load_yaml_tree(path)


def target_char_cfg(data: st.DataObject) -> None:
    import yaml

    from amateur_drawings.animate.character import load_character

    folder = FIXTURES.character()
    tree = mutate_json(data, FIXTURES.char_cfg)
    try:
        text = yaml.safe_dump(tree, allow_unicode=True)
    except (ValueError, yaml.YAMLError):
        return
    (folder / "char_cfg.yaml").write_text(text, encoding="utf-8")
    load_character(folder)


def target_mask_runs(data: st.DataObject) -> None:
    from amateur_drawings.annotate.labelstudio import label_studio_rle_decode
    from amateur_drawings.annotate.records import runs_to_mask

    height = data.draw(st.sampled_from([0, 1, 3, -2, 70000, 2 ** 31, 2 ** 16]) | st.integers(-5, 50), label="h")
    width = data.draw(st.sampled_from([0, 1, 4, -2, 70000, 2 ** 33]) | st.integers(-5, 50), label="w")
    if data.draw(st.booleans(), label="editor runs"):
        runs = data.draw(st.lists(st.sampled_from([0, 1, 2, 2 ** 62, 2 ** 63 - 1, 2 ** 64, -1]) | st.integers(0, 200),
                                  max_size=12) | json_values(), label="runs")
        if data.draw(st.booleans(), label="complete") and isinstance(runs, list) and height > 0 and width > 0:
            rest = height * width - sum(r for r in runs if isinstance(r, int))
            runs = runs + [rest]  # covers the image exactly when the runs are well-formed
        mask = runs_to_mask(runs, height, width, "fuzz mask")
        assert mask.shape == (height, width)
    else:
        stream = data.draw(st.lists(st.integers(0, 255), max_size=40) | json_values(), label="rle")
        mask = label_studio_rle_decode(stream, height, width, "fuzz rle")
        assert mask.shape == (height, width)


def target_save_body(data: st.DataObject) -> None:
    from amateur_drawings.animate.character import load_character
    from amateur_drawings.annotate import CharacterSource

    folder = FIXTURES.folder / "save"
    if folder.exists():
        shutil.rmtree(folder)
    shutil.copytree(FIXTURES.character(), folder)
    (folder / "char_cfg.yaml").write_bytes(FIXTURES.char_cfg_text)
    source = CharacterSource(folder)
    item = source.item("character")
    figures = mutate_json(data, [{k: item["figures"][0][k] for k in ("id", "bbox", "mask", "keypoints")}])
    source.save("character", item["revision"], json.loads(json.dumps(figures)))
    load_character(folder)  # what was saved loads


class _FakeBackend:
    def __init__(self, metadata: dict, source: str = "fuzz.onnx"):
        self.metadata, self.source = metadata, source

    def run(self, image):  # pragma: no cover - never reached by the constructors
        raise AssertionError


def target_onnx_metadata(data: st.DataObject) -> None:
    from amateur_drawings.inference.detector import DetectorPredictor
    from amateur_drawings.inference.metadata import detector_metadata, parse_metadata, pose_metadata
    from amateur_drawings.inference.pose import PosePredictor

    pose = data.draw(st.booleans(), label="pose")
    fixed = data.draw(st.sampled_from([None, (64, 96)]), label="fixed size")
    props = pose_metadata("fuzz", (192, 256), 4) if pose else detector_metadata("fuzz", 0.5, input_hw=fixed)
    for _ in range(data.draw(st.integers(1, 3), label="mutations")):
        key = data.draw(st.sampled_from(sorted(props)), label="key")
        if data.draw(st.booleans(), label="delete"):
            props.pop(key, None)
        else:
            props[key] = data.draw(st.sampled_from(HOSTILE_TEXT + [json.dumps(v) for v in HOSTILE[:20]
                                                                   if not isinstance(v, float) or math.isfinite(v)])
                                   | st.text(max_size=10), label="value")
    metadata = parse_metadata(props, "fuzz.onnx")
    (PosePredictor if pose else DetectorPredictor)(_FakeBackend(metadata))


TARGETS: dict[str, Callable[[st.DataObject], None]] = {
    "cvat": target_cvat, "labelstudio": target_labelstudio, "coco": target_coco, "bvh": target_bvh,
    "yaml": target_yaml, "char_cfg": target_char_cfg, "mask_runs": target_mask_runs, "save_body": target_save_body,
    "onnx_metadata": target_onnx_metadata,
}


TRIED = [0]  # inputs of the batch in progress (a failing batch's count)


class _InputTimeout(Exception):
    """An input ran past --input-timeout-s (a hang)."""


def run_target(name: str, examples: int, seed: int | None, input_timeout_s: float) -> dict:
    """One hypothesis run of ``examples`` inputs; returns the counts (raises on the first failing input)."""
    counts = {"inputs": 0, "errors": 0}
    target = TARGETS[name]
    TRIED[0] = 0

    def on_alarm(signum, frame):
        raise _InputTimeout(f"{name}: an input took more than {input_timeout_s} s of CPU time")

    # CPU time, not wall time: on a shared machine at load 30 a quick input can wait seconds for a core.
    signal.signal(signal.SIGPROF, on_alarm)

    @settings(max_examples=examples, deadline=None, database=None, derandomize=seed is not None,
              suppress_health_check=list(HealthCheck), print_blob=True)
    @given(st.data())
    def fuzz(data):
        counts["inputs"] += 1
        TRIED[0] += 1
        signal.setitimer(signal.ITIMER_PROF, input_timeout_s)
        try:
            target(data)
        except AmateurDrawingsError:
            counts["errors"] += 1
        finally:
            signal.setitimer(signal.ITIMER_PROF, 0)

    fuzz()
    return counts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--target", default="all", choices=["all", *TARGETS])
    parser.add_argument("--minutes", type=float, help="fuzz each target for this long (in batches of --examples)")
    parser.add_argument("--examples", type=int, default=100,
                        help="inputs per batch (default 100); a --minutes run checks its time between batches")
    parser.add_argument("--seed", type=int, help="derandomise (the suite's small budget uses this)")
    parser.add_argument("--memory-gib", type=float, default=2.0, help="RLIMIT_AS of this process (default 2 GiB)")
    parser.add_argument("--input-timeout-s", type=float, default=20.0,
                        help="one input taking more CPU time than this fails (default 20 s)")
    args = parser.parse_args(argv)
    global FIXTURES
    FIXTURES = Fixtures()
    import logging

    logging.disable(logging.WARNING)  # the parsers' warnings about weak evidence would flood the output
    # Import what the targets use before the limit: shared libraries map their size in address space once.
    import cv2  # noqa: F401
    import numpy  # noqa: F401
    import onnxruntime  # noqa: F401
    import pycocotools.mask  # noqa: F401

    limit = int(args.memory_gib * 2 ** 30)
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    names = list(TARGETS) if args.target == "all" else [args.target]
    failed = False
    try:
        for name in names:
            print(f"fuzzing {name}", flush=True)
            start, counts = time.monotonic(), {"inputs": 0, "errors": 0}
            while True:
                try:
                    batch = run_target(name, args.examples, args.seed, args.input_timeout_s)
                except Exception as error:  # hypothesis re-raises the shrunk failure after printing its input
                    import traceback

                    traceback.print_exc()
                    print(f"{name}: FAILED after {counts['inputs'] + TRIED[0]} inputs: {type(error).__name__}: "
                          f"{str(error)[:500]}", flush=True)
                    failed = True
                    break
                counts = {key: counts[key] + batch[key] for key in counts}
                elapsed = time.monotonic() - start
                if args.minutes is not None:
                    print(f"  {name}: {counts['inputs']} inputs after {elapsed:.0f} s", flush=True)
                if args.minutes is None or elapsed >= 60 * args.minutes:
                    break
            elapsed = time.monotonic() - start
            print(f"{name}: {counts['inputs']} inputs in {elapsed:.0f} s ({counts['inputs'] / max(elapsed, 1e-9):.1f}"
                  f"/s), {counts['errors']} refused with the toolkit's errors, no crash, hang or allocation above "
                  f"{args.memory_gib:g} GiB" if not failed else f"{name}: stopped", flush=True)
            if failed:
                break
    finally:
        shutil.rmtree(FIXTURES.folder, ignore_errors=True)
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}, cpus {os.cpu_count()}", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
