"""Issue 21, the C extension: ``_native.c`` built with AddressSanitizer and UndefinedBehaviorSanitizer (any
undefined behaviour aborts) runs fuzzed renderer inputs (canvas sizes, origins and scales, vertices far off the
frame, NaN and infinite, draw orders out of range, mismatched buffers given straight to ``render_mesh``) and GIFs
of fuzzed frames written through the public writer, under hypothesis: no bad memory access, no undefined behaviour,
only the toolkit's errors or ``ValueError`` for refused buffers. The sanitized build stands in for the installed
one as ``amateur_drawings.animate._native``, so the test does not depend on how the encoder calls it."""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import pytest
from c_build import c_compiler

import amateur_drawings.animate as animate_package

SOURCE = Path(animate_package.__file__).with_name("_native.c")
COMPILER = c_compiler()
REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(COMPILER is None or not SOURCE.exists(), reason="needs _native.c and a C compiler")

FUZZ = textwrap.dedent("""
    import importlib.util, math, sys, tempfile
    from pathlib import Path
    import numpy as np
    spec = importlib.util.spec_from_file_location("amateur_drawings.animate._native", sys.argv[1])
    sanitized = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(sanitized)
    import amateur_drawings.animate
    sys.modules["amateur_drawings.animate._native"] = sanitized
    from amateur_drawings.animate.native import native
    assert native is sanitized
    from hypothesis import HealthCheck, given, settings, strategies as st
    from amateur_drawings.animate.animation import rig_character
    from amateur_drawings.animate.character import load_character
    from amateur_drawings.animate.output.gif import gif_fps, write_gif
    from amateur_drawings.animate.render import RASTER_EXPAND_PX, Canvas
    from amateur_drawings.errors import AmateurDrawingsError
    from amateur_drawings.sample_data import sample_character

    rigged = rig_character(load_character(sample_character("char2")))
    renderer, rest = rigged.renderer, rigged.mesh.vertices.astype(np.float64)
    groups = len(renderer._group_triangles)
    WILD = [0.0, -0.0, 1e-30, 1e30, -1e30, 1e308, -1e308, math.nan, math.inf, -math.inf, 3e9, -3e9, 2.0 ** 31,
            -(2.0 ** 31), 65535.5]
    numbers = st.sampled_from(WILD) | st.floats(-1e4, 1e4)
    examples = int(sys.argv[2])
    out = Path(tempfile.mkdtemp())
    counts = {"renders": 0, "refused": 0, "gifs": 0}

    @settings(max_examples=examples, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(st.data())
    def renders(data):
        width, height = data.draw(st.integers(1, 400)), data.draw(st.integers(1, 400))
        canvas = Canvas(width=width, height=height, origin=(data.draw(numbers), data.draw(numbers)),
                        scale=data.draw(st.sampled_from([1.0, 0.5, 0.0, -1.0, 1e-30, 1e30, math.nan, math.inf])
                                        | st.floats(0.01, 10)))
        vertices = rest * data.draw(st.floats(0.01, 4)) + data.draw(st.floats(-500, 500))
        for _ in range(data.draw(st.integers(0, 6))):
            vertices[data.draw(st.integers(0, len(vertices) - 1)), data.draw(st.integers(0, 1))] = data.draw(numbers)
        order = data.draw(st.lists(st.integers(-3, groups + 3), max_size=groups + 4))
        try:
            frame = renderer.render(vertices, order, canvas)
            assert frame.shape == (height, width, 4)
            counts["renders"] += 1
        except (AmateurDrawingsError, ValueError):
            counts["refused"] += 1

    @settings(max_examples=examples, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(st.data())
    def raw_calls(data):
        # render_mesh given buffers that disagree with the sizes it is told: refused, never read past
        corners, texture_x, texture_y = renderer._ordered(list(range(groups)))
        width, height = data.draw(st.integers(0, 50)), data.draw(st.integers(0, 50))
        frame = np.zeros((data.draw(st.integers(0, 50)), data.draw(st.integers(0, 50)), 4), np.uint8)
        bad = corners.copy()
        if data.draw(st.booleans()) and bad.size:
            bad.flat[data.draw(st.integers(0, bad.size - 1))] = data.draw(st.sampled_from([-1, len(rest), 2 ** 40]))
        texture = renderer.texture
        texture_w = data.draw(st.sampled_from([texture.shape[1], texture.shape[1] + 1, 0, 1]))
        texture_h = data.draw(st.sampled_from([texture.shape[0], texture.shape[0] + 7, 0]))
        vertices = rest[: data.draw(st.sampled_from([len(rest), len(rest) - 1, 0]))]
        try:
            native.render_mesh(frame, width, height, np.ascontiguousarray(vertices), 0.0, 0.0, 1.0, bad, texture_x,
                               texture_y, texture, texture_w, texture_h, RASTER_EXPAND_PX)
        except (ValueError, TypeError, OverflowError):
            counts["refused"] += 1

    @settings(max_examples=max(5, examples // 4), deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(st.data())
    def gifs(data):
        height, width = data.draw(st.integers(1, 160)), data.draw(st.integers(1, 160))
        rng = np.random.default_rng(data.draw(st.integers(0, 2 ** 32 - 1)))
        frames = []
        for _ in range(data.draw(st.integers(1, 4))):
            frame = rng.integers(0, 256, (height, width, 4), dtype=np.uint8)
            alpha = data.draw(st.sampled_from(["any", "clear", "opaque", "half"]))
            frame[..., 3] = {"any": frame[..., 3], "clear": 0, "opaque": 255,
                             "half": np.where(rng.random((height, width)) < 0.5, 255, 0)}[alpha]
            frames.append(frame)
        try:
            write_gif(out / "fuzz.gif", frames, gif_fps(data.draw(st.sampled_from([1, 10, 25, 50]))),
                      colours=data.draw(st.sampled_from([2, 16, 64, 255])))
            counts["gifs"] += 1
        except AmateurDrawingsError:
            counts["refused"] += 1

    renders()
    raw_calls()
    gifs()
    print("clean", counts)
""")


def _run_sanitized(source: Path, fuzz: str, examples: str, tmp_path: Path,
                   timeout: int) -> subprocess.CompletedProcess:
    """Build ``source`` with AddressSanitizer + UBSan into ``tmp_path``, run the ``fuzz`` script on it with
    ``examples`` hypothesis examples per target, and check it ran clean; the finished run."""
    runtime = subprocess.run([COMPILER, "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()
    assert os.path.isabs(runtime) and Path(runtime).exists(), f"{COMPILER} has no AddressSanitizer runtime"
    target = tmp_path / f"{source.stem}_sanitized.so"
    command = [COMPILER, "-shared", "-fPIC", "-O1", "-g", "-fno-omit-frame-pointer", "-ffp-contract=off",
               "-fno-math-errno", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
               f"-I{sysconfig.get_paths()['include']}", str(source), "-o", str(target)]
    built = subprocess.run(command, capture_output=True, text=True)
    assert built.returncode == 0, built.stderr[-3000:]
    env = {**os.environ, "LD_PRELOAD": runtime, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
           "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=0:exitcode=23",
           "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1:exitcode=24", "OMP_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1"}
    run = subprocess.run([sys.executable, "-c", fuzz, str(target), examples], capture_output=True, text=True,
                         env=env, timeout=timeout)
    assert run.returncode == 0 and "clean" in run.stdout, (run.returncode, run.stderr[-4000:])
    assert "AddressSanitizer" not in run.stderr and "runtime error" not in run.stderr, run.stderr[-4000:]
    return run


def test_sanitized_extension_survives_fuzzed_renderer_inputs(tmp_path):
    _run_sanitized(SOURCE, FUZZ, "60", tmp_path, 900)


SOLVE_SOURCE = SOURCE.with_name("_solve.c")
SOLVE_FUZZ = textwrap.dedent("""
    import importlib.util, math, sys
    import numpy as np
    spec = importlib.util.spec_from_file_location("amateur_drawings.animate._solve", sys.argv[1])
    sanitized = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(sanitized)
    import amateur_drawings.animate
    sys.modules["amateur_drawings.animate._solve"] = sanitized
    from amateur_drawings.animate.native import solve
    assert solve is sanitized
    from hypothesis import HealthCheck, given, settings, strategies as st
    from amateur_drawings.animate import arap
    from amateur_drawings.animate.character import load_character
    from amateur_drawings.animate.mesh import build_mesh
    from amateur_drawings.errors import AmateurDrawingsError
    from amateur_drawings.sample_data import sample_character

    character = load_character(sample_character("char2"))
    mesh = build_mesh(character.mask, character.skeleton, target_vertices=300)
    deformer = arap.ArapDeformer(mesh.vertices, mesh.triangles, character.skeleton.positions)
    handles = character.skeleton.positions
    examples = int(sys.argv[2])
    counts = {"deforms": 0, "refused": 0}
    WILD = [0.0, 1e300, -1e300, math.nan, math.inf, 3e9]

    @settings(max_examples=examples, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(st.data())
    def deforms(data):
        moved = handles[None] + data.draw(st.floats(-200, 200)) * np.random.default_rng(
            data.draw(st.integers(0, 2 ** 32 - 1))).normal(size=(data.draw(st.integers(1, 5)),) + handles.shape)
        if data.draw(st.booleans()):
            moved.flat[data.draw(st.integers(0, moved.size - 1))] = data.draw(st.sampled_from(WILD))
        assert deformer.deform(moved).shape == (len(moved), len(mesh.vertices), 2)
        counts["deforms"] += 1

    @settings(max_examples=examples, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(st.data())
    def raw_calls(data):
        # Envelopes and sparse products whose shapes disagree with their buffers: refused, never read past.
        n = data.draw(st.integers(1, 12))
        first = np.array([data.draw(st.integers(-2, i + 2)) for i in range(n)], np.int64)
        offsets = np.concatenate([[data.draw(st.integers(-1, 1))], np.cumsum(np.arange(n) - first + 1)]).astype(np.int64)
        entries = max(int(offsets[-1]), 0) + data.draw(st.integers(-2, 2))
        envelope = np.random.default_rng(n).normal(size=max(entries, 0)) + 4.0
        columns = data.draw(st.integers(-1, 4))
        try:
            solve.envelope_factor(first, offsets, envelope)
            solve.envelope_solve(first, offsets, envelope, np.ones(max(n * columns, 0)), columns)
        except (ValueError, TypeError, OverflowError):
            counts["refused"] += 1
        rows = data.draw(st.integers(0, 6))
        indptr = np.sort(np.random.default_rng(rows).integers(0, 8, rows + 1)).astype(np.int64)
        indptr[0] = data.draw(st.sampled_from([0, 0, 1]))
        indices = np.random.default_rng(rows + 1).integers(-1, 6, max(int(indptr[-1]), 0) + data.draw(
            st.integers(-1, 1))).astype(np.int64)
        try:
            solve.csr_matmul(indptr, indices, np.ones(len(indices)), np.ones((5, 3)), 3, np.zeros((rows, 3)))
        except (ValueError, TypeError, OverflowError):
            counts["refused"] += 1

    deforms()
    raw_calls()
    print("clean", counts)
""")


def test_sanitized_solver_survives_fuzzed_inputs(tmp_path):
    run = _run_sanitized(SOLVE_SOURCE, SOLVE_FUZZ, "40", tmp_path, 600)
    assert "'refused': 0" not in run.stdout  # the bad shapes were met and refused
