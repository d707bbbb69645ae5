"""Other builds of the C extension, compiled here from ``_native.c``: the portable code (no SSE2, as on CPUs other
than x86-64) must give the same bytes as the installed build, and an AddressSanitizer build must find no bad memory
access over renders with wild vertices and GIF frames of awkward sizes."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import pytest
from c_build import c_compiler

import amateur_drawings.animate as animate_package
from amateur_drawings.animate.native import native

SOURCE = Path(animate_package.__file__).with_name("_native.c")
COMPILER = c_compiler()
pytestmark = pytest.mark.skipif(native is None or COMPILER is None or not SOURCE.exists(),
                                reason="needs the built extension, its source and a C compiler")


def _build(tmp_path: Path, name: str, *flags: str) -> Path:
    """``_native.c`` compiled with ``flags`` into ``tmp_path / name / _native.so``."""
    include = sysconfig.get_paths()["include"]
    target = tmp_path / name / "_native.so"
    target.parent.mkdir(parents=True)
    command = [COMPILER, "-shared", "-fPIC", "-O2", "-ffp-contract=off", "-fno-math-errno", f"-I{include}", *flags,
               str(SOURCE), "-o", str(target)]
    built = subprocess.run(command, capture_output=True, text=True)
    assert built.returncode == 0, built.stderr[-3000:]
    return target


def _load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(f"{name}._native", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


#: Renders of three real characters with wild vertices (far off the frame, NaN) and GIF frames of awkward sizes.
STRESS = textwrap.dedent("""
    import sys
    import numpy as np
    from amateur_drawings.animate import render
    from amateur_drawings.animate.output import gif
    from amateur_drawings.animate.output.gif_palette import gif_palette
    from amateur_drawings.animate.animation import animate, rig_character
    from amateur_drawings.animate.character import load_character
    from amateur_drawings.sample_data import sample_character

    def stress(native, collect):
        rng = np.random.default_rng(0)
        saved = render.native, gif.native
        render.native = gif.native = native
        try:
            for name in ("char1", "char2", "char3"):
                rigged = rig_character(load_character(sample_character(name)))
                clip = animate(rigged, "dab", max_frames=12, max_size_px=240)
                vertices = rigged.deform(clip.retargeted[0].joint_positions)
                canvas = render.fit_canvas([vertices], max_size_px=240)
                for f in range(len(vertices)):
                    for far in (None, 1e20, -3e9, np.nan):
                        wild = vertices[f].copy()
                        if far is not None:
                            wild[rng.integers(0, len(wild), 5)] = (far, -far)
                        collect(rigged.renderer.render(wild, clip.retargeted[0].draw_order[f], canvas).tobytes())
                palette = gif_palette(clip.frames)
                height, width = clip.frames[0].shape[:2]
                for frame in clip.frames:
                    collect(repr(native.gif_frame(frame, width, height, palette.lookup)))
            for height, width in ((1, 1), (1, 7), (7, 1), (2, 300), (300, 2), (64, 64), (700, 900)):
                for kind in range(4):
                    frame = rng.integers(0, 256, (height, width, 4), dtype=np.uint8)  # kind 0: any alpha
                    if kind == 1:
                        frame[..., 3] = 0
                    elif kind == 2:
                        frame[..., 3] = 255
                    elif kind == 3:
                        frame[..., 3] = np.where(rng.random((height, width)) < 0.5, 255, 0)
                    lookup = gif_palette([frame], colours=255).lookup
                    collect(repr(native.gif_frame(frame, width, height, lookup)))
        finally:
            render.native, gif.native = saved
""")


def _stress(native_module) -> list:
    namespace: dict = {}
    exec(compile(STRESS, "stress", "exec"), namespace)
    outputs: list = []
    namespace["stress"](native_module, outputs.append)
    return outputs


def test_the_portable_build_gives_the_same_frames_and_gif_data(tmp_path):
    portable = _load(_build(tmp_path, "portable", "-U__SSE2__"), "portable")
    assert _stress(portable) == _stress(native)


def test_an_address_sanitizer_build_finds_no_bad_memory_access(tmp_path):
    # GCC ships its AddressSanitizer runtime (Debian's gcc depends on libasan); the name alone means it has none.
    runtime = subprocess.run([COMPILER, "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()
    assert os.path.isabs(runtime) and Path(runtime).exists(), f"{COMPILER} has no AddressSanitizer runtime"
    checked = _build(tmp_path, "asan", "-g", "-fsanitize=address", "-fno-omit-frame-pointer")
    script = STRESS + textwrap.dedent(f"""
        import importlib.util
        spec = importlib.util.spec_from_file_location("asan._native", {str(checked)!r})
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        stress(module, lambda item: None)
        print("clean")
    """)
    env = {**os.environ, "LD_PRELOAD": runtime, "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=0:exitcode=23",
           "OMP_NUM_THREADS": "1"}
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=600)
    assert run.returncode == 0 and "clean" in run.stdout, run.stderr[-4000:]
    assert "AddressSanitizer" not in run.stderr
