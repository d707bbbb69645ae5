"""The animation's C inner loops (``_native``) against the numpy + OpenCV renderer and the GIF decoders of Pillow and
ffmpeg: the same frames, and GIFs that decode to exactly the quantised frames."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from c_build import can_build_extensions
from PIL import Image

from amateur_drawings.animate import render as render_module
from amateur_drawings.animate.output import ffmpeg as ffmpeg_module
from amateur_drawings.animate.output import gif as gif_module
from amateur_drawings.animate.animation import animate, rig_character
from amateur_drawings.animate.character import load_character
from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.output.gif import decode_gif, gif_fps, open_gif, write_gif
from amateur_drawings.animate.output.gif_palette import GifPalette, gif_palette
from amateur_drawings.animate.native import native
from amateur_drawings.animate.render import fit_canvas
from amateur_drawings.sample_data import sample_character

needs_native = pytest.mark.skipif(native is None, reason="the C extension is not built")


def test_the_extension_is_used_exactly_where_it_can_be_built():
    """The extension is optional (no compiler: the fallbacks are the package); where one is, a failed build must not
    go unnoticed as a slower package, and AMATEUR_DRAWINGS_NATIVE=0 switches it off."""
    buildable = can_build_extensions()
    switched_off = os.environ.get("AMATEUR_DRAWINGS_NATIVE", "1") == "0"
    assert (native is not None) == (buildable and not switched_off), (
        "amateur_drawings.animate._native is not built: reinstall (pip install -e .)" if buildable else
        "an extension is in use where no compiler could have built it")


def test_the_extension_can_be_switched_off():
    code = "from amateur_drawings.animate.native import native; print(native is None)"
    out = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, AMATEUR_DRAWINGS_NATIVE="0"),
                         capture_output=True, text=True, check=True).stdout
    assert out.strip() == "True"


def test_the_job_without_the_extensions_writes_a_gif_pillow_plays(tmp_path):
    """The fallbacks (numpy renderer, ffmpeg's exact GIF, SciPy's ARAP), as where no compiler built the extensions."""
    code = ("import sys; from amateur_drawings.cli.main import main; "
            f"assert main(['animate', '--character', 'char1', '--motion', 'dab', '--max-frames', '4', '--max-size', "
            f"'96', '--out', {str(tmp_path / 'x.gif')!r}]) == 0; "
            "from amateur_drawings.animate.native import native, solve; assert native is None and solve is None; "
            "assert 'scipy' in sys.modules")
    subprocess.run([sys.executable, "-c", code], env=dict(os.environ, AMATEUR_DRAWINGS_NATIVE="0"), check=True)
    decoded = decode_gif(tmp_path / "x.gif")
    assert len(decoded) == 4 and all(frame.shape == decoded[0].shape for frame in decoded)
    assert all((frame[..., 3] == 255).sum() > 100 for frame in decoded)  # the figure, drawn in every frame


@pytest.fixture(scope="module")
def clips():
    """Per real character: the rig, some frames' vertices and draw orders of ``dab``, and its canvas."""
    out = {}
    for name in ("char1", "char2", "char3"):
        rigged = rig_character(load_character(sample_character(name)))
        clip = animate(rigged, "dab", max_frames=40, max_size_px=400)
        vertices = rigged.deform(clip.retargeted[0].joint_positions)
        out[name] = (rigged, vertices, clip.retargeted[0].draw_order, fit_canvas([vertices], max_size_px=400))
    return out


def _both(monkeypatch, renderer, vertices, order, canvas):
    monkeypatch.setattr(render_module, "native", None)
    fallback = renderer.render(vertices, order, canvas)
    monkeypatch.setattr(render_module, "native", native)
    return fallback, renderer.render(vertices, order, canvas)


@needs_native
@pytest.mark.parametrize("name", ["char1", "char2", "char3"])
def test_c_renderer_draws_the_numpy_renderers_frames(clips, name, monkeypatch):
    rigged, vertices, orders, canvas = clips[name]
    differing, drawn = 0, 0
    for f in range(0, len(vertices), 3):
        fallback, ours = _both(monkeypatch, rigged.renderer, vertices[f], orders[f], canvas)
        difference = np.abs(fallback.astype(np.int16) - ours)
        assert difference.max() <= 1  # float32 rounding in OpenCV's SIMD bilinear sampling, at most one level
        assert np.array_equal(fallback[..., 3] > 0, ours[..., 3] > 0)  # the same pixels covered
        differing += int((difference > 0).any(axis=2).sum())
        drawn += int((fallback[..., 3] > 0).sum())
    assert drawn > 10_000 and differing <= drawn * 1e-3


@needs_native
def test_c_renderer_clips_to_the_frame_and_the_texture_and_skips_degenerate_triangles(clips, monkeypatch):
    rigged, vertices, orders, canvas = clips["char2"]
    shifted = vertices[5] + np.array([-0.6, 0.45]) * np.ptp(vertices[5], axis=0)  # partly off the canvas
    collapsed = vertices[5].copy()
    collapsed[rigged.mesh.triangles[:200].ravel()] = collapsed[rigged.mesh.triangles[0, 0]]  # zero-area triangles
    for points in (shifted, collapsed, vertices[5] * 3.0):
        fallback, ours = _both(monkeypatch, rigged.renderer, points, orders[5], canvas)
        assert np.abs(fallback.astype(np.int16) - ours).max() <= 1
        assert np.array_equal(fallback[..., 3] > 0, ours[..., 3] > 0)
    broken = vertices[5].copy()
    broken[rigged.mesh.triangles[:50].ravel()] = np.nan
    frame = rigged.renderer.render(broken, orders[5], canvas)  # no crash; the rest drawn
    assert frame.shape == (canvas.height, canvas.width, 4) and (frame[..., 3] > 0).any()
    for far in (1e6, 3e9, 1e20, -1e20):  # a vertex far off the frame: no integer overflow into an index
        wild = vertices[5].copy()
        wild[rigged.mesh.triangles[7, 0]] = (far, -far)
        guard = np.zeros((canvas.height + 2, canvas.width, 4), np.uint8)
        inner = guard[1:-1]
        assert inner.flags.c_contiguous
        frame = rigged.renderer.render(wild, orders[5], canvas, out=inner)
        assert not guard[0].any() and not guard[-1].any()  # nothing written outside the frame
        assert (frame[..., 3] > 0).sum() > 1000


@needs_native
def test_c_renderer_refuses_bad_buffers():
    texture = np.zeros((4, 4, 4), np.uint8)
    frame = np.zeros((8, 8, 4), np.uint8)
    corners = np.array([[0], [1], [5]], np.int64)  # vertex 5 of 3
    uv = np.zeros((3, 1), np.float32)
    vertices = np.zeros((3, 2))
    with pytest.raises(ValueError, match="corner 2 names vertex 5 of 3"):
        native.render_mesh(frame, 8, 8, vertices, 0.0, 0.0, 1.0, corners, uv, uv, texture, 4, 4, 0.5)
    with pytest.raises(ValueError, match="frame: 256 bytes, expected 1024"):
        native.render_mesh(frame, 16, 16, vertices, 0.0, 0.0, 1.0, corners[:, :0], uv, uv, texture, 4, 4, 0.5)


def _expected(palette: GifPalette, frame: np.ndarray) -> np.ndarray:
    indices = palette.indices(frame)
    out = np.zeros(frame.shape, np.uint8)
    opaque = indices != 255
    out[opaque, :3] = palette.colours[indices[opaque]]
    out[opaque, 3] = 255
    return out


def _hard_frames() -> list[np.ndarray]:
    """Frames that exercise the encoder: empty, one opaque pixel, noise of 200 colours (12-bit codes and full string
    tables), a flat colour (long strings), a figure with holes."""
    rng = np.random.default_rng(5)
    height, width = 90, 70
    frames = [np.zeros((height, width, 4), np.uint8)]
    single = np.zeros((height, width, 4), np.uint8)
    single[89, 69] = (10, 200, 30, 255)
    frames.append(single)
    noise = rng.integers(0, 256, (height, width, 4), dtype=np.uint8)
    noise[..., 3] = np.where(rng.random((height, width)) < 0.9, 255, 0)
    frames.append(noise)
    flat = np.zeros((height, width, 4), np.uint8)
    flat[5:80, 3:60] = (250, 240, 10, 255)
    frames.append(flat)
    holes = flat.copy()
    holes[20:40, 10:30, 3] = 100  # below the opacity threshold: transparent
    frames.append(holes)
    return frames


@needs_native
def test_c_gif_decodes_to_the_quantised_frames_in_pillow_and_ffmpeg(tmp_path):
    import imageio_ffmpeg

    frames = _hard_frames()
    palette = gif_palette(frames, colours=200, tolerance=0)  # exact LZW (the lossy one: test_lossy_gif_...)
    path = write_gif(tmp_path / "hard.gif", frames, 25.0, palette=palette, parts=1)
    expected = [_expected(palette, frame) for frame in frames]
    decoded = decode_gif(path)
    assert len(decoded) == len(frames)
    for got, want in zip(decoded, expected):
        assert np.array_equal(got, want)
    reader = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgba", bpp=4)
    meta = next(reader)
    assert tuple(meta["size"]) == (70, 90)
    by_ffmpeg = [np.frombuffer(raw, np.uint8).reshape(90, 70, 4) for raw in reader]
    assert len(by_ffmpeg) == len(frames)
    for got, want in zip(by_ffmpeg, expected):
        opaque = want[..., 3] == 255
        assert np.array_equal(got[..., 3] == 255, opaque) and np.array_equal(got[opaque], want[opaque])
    with Image.open(path) as image:
        assert image.info["loop"] == 0 and image.info["duration"] == 40


@needs_native
def test_c_gif_of_a_clip_matches_ffmpegs_gif_of_it(tmp_path, monkeypatch):
    rigged = rig_character(load_character(sample_character("char3")))
    clip = animate(rigged, "jumping", fps=gif_fps(25.0), max_frames=30, max_size_px=300)
    palette = gif_palette(clip.frames, tolerance=0)  # ffmpeg's GIFs are exact
    ours = write_gif(tmp_path / "ours.gif", clip.frames, clip.fps, palette=palette)
    threaded = write_gif(tmp_path / "threaded.gif", clip.frames, clip.fps, palette=palette, parts=2)
    assert ours.read_bytes() == threaded.read_bytes()
    monkeypatch.setattr(gif_module, "native", None)
    ffmpeg = write_gif(tmp_path / "ffmpeg.gif", clip.frames, clip.fps, palette=palette, parts=1)
    for a, b in zip(decode_gif(ours), decode_gif(ffmpeg), strict=True):
        assert np.array_equal(a, b)


@needs_native
def test_c_gif_stream_refuses_a_frame_of_another_size_naming_the_file(tmp_path):
    frames = _hard_frames()
    with pytest.raises(AnimationError, match=r"odd\.gif: frame 1 is 70x89, the clip 70x90"):
        with open_gif(tmp_path / "odd.gif", (70, 90), 25.0, gif_palette(frames)) as sink:
            sink.write(frames[0])
            sink.write(frames[1][:-1])
            for _ in range(20):
                sink.write(frames[2])
    assert not list(tmp_path.iterdir())


@needs_native
def test_streamed_clip_not_kept_writes_the_same_files(tmp_path):
    from amateur_drawings.animate.animation import animate_to

    rigged = rig_character(load_character(sample_character("char1")))
    options = dict(fps=gif_fps(25.0), max_frames=30, max_size_px=200)
    kept, _ = animate_to(rigged, "dab", [tmp_path / "kept.gif"], **options)
    dropped, _ = animate_to(rigged, "dab", [tmp_path / "dropped.gif", tmp_path / "dropped.mp4"], keep_frames=False,
                            **options)
    assert dropped.frames == [] and dropped.num_frames == kept.num_frames == 30
    assert dropped.size_wh == kept.size_wh == (kept.frames[0].shape[1], kept.frames[0].shape[0])
    assert (tmp_path / "kept.gif").read_bytes() == (tmp_path / "dropped.gif").read_bytes()
    assert (tmp_path / "dropped.mp4").stat().st_size > 1000
    with pytest.raises(AnimationError, match="keep_frames=False needs sinks"):
        animate(rigged, "dab", keep_frames=False, **options)


@needs_native
def test_frames_drawn_by_several_threads_are_the_frames_drawn_in_order(tmp_path):
    """A streamed clip's frames are drawn by RENDER_THREADS threads, ahead of the writers: each is the frame the
    single-threaded drawing of a clip without writers gives, in its place."""
    from amateur_drawings.animate import animation
    from amateur_drawings.animate.animation import animate_to

    assert animation.RENDER_THREADS > 1
    rigged = rig_character(load_character(sample_character("char1")))
    options = dict(fps=gif_fps(25.0), max_frames=40, max_size_px=200)
    serial = animate(rigged, "dab", **options)
    streamed, _ = animate_to(rigged, "dab", [tmp_path / "x.gif"], **options)
    assert len(streamed.frames) == len(serial.frames) == 40
    for number, (a, b) in enumerate(zip(serial.frames, streamed.frames)):
        assert np.array_equal(a, b), f"frame {number}"


def test_the_character_job_imports_no_module_it_does_not_use():
    """Start-up is a third of the job: pydantic (a shipped clip's retarget config comes from configs/plans.json) and
    NumPy's masked arrays (np.unique's import) stay out of it."""
    code = ("import sys; from amateur_drawings.animate.animation import pose, rig_character; "
            "from amateur_drawings.animate.character import load_character; "
            "from amateur_drawings.sample_data import sample_character; "
            "rigged = rig_character(load_character(sample_character('char1'))); "
            "rigged.deform(pose(rigged, 'dab', max_frames=3)[0].joint_positions); "
            "unused = [m for m in ('pydantic', 'numpy.ma', 'scipy', 'torch') if m in sys.modules]; "
            "assert not unused, unused")
    subprocess.run([sys.executable, "-c", code], check=True, env=dict(os.environ, AMATEUR_DRAWINGS_NATIVE="1"))


def test_a_writer_failing_mid_stream_with_reused_buffers_raises_and_leaves_nothing(tmp_path, monkeypatch):
    """keep_frames=False hands buffers back through every writer's ``done``: a writer whose encoder dies mid-clip
    must not leave the renderer waiting for a buffer, nor any file behind."""
    import threading

    from amateur_drawings.animate.animation import animate_to

    def dying_feed(path, writer, frames, size_wh, codec, encode):
        for number, _ in enumerate(frames):
            if number == 3:
                writer.close()
                raise AnimationError(f"{path}: ffmpeg could not write the {codec} file: stand-in failure")

    monkeypatch.setattr(ffmpeg_module, "feed_writer", dying_feed)
    rigged = rig_character(load_character(sample_character("char2")))
    outcome = {}

    def run():
        try:
            animate_to(rigged, "dab", [tmp_path / "good.gif", tmp_path / "bad.mp4"], keep_frames=False,
                       fps=gif_fps(25.0), max_frames=60, max_size_px=160)
        except AnimationError as error:
            outcome["error"] = str(error)

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    worker.join(120)
    assert not worker.is_alive(), "animate_to hung after a writer failed"
    assert "bad.mp4" in outcome.get("error", "") and "stand-in failure" in outcome["error"]
    assert not list(tmp_path.iterdir())


@needs_native
def test_lossy_gif_keeps_every_pixel_within_the_tolerance_and_is_smaller(tmp_path):
    from amateur_drawings.animate.output.gif_palette import near_table

    rigged = rig_character(load_character(sample_character("char1")))
    clip = animate(rigged, "dab", fps=gif_fps(25.0), max_frames=12, max_size_px=256)
    exact = gif_palette(clip.frames, colours=16, tolerance=0)
    lossy = gif_palette(clip.frames, colours=16, tolerance=7.0)
    assert exact.near is None and np.array_equal(exact.colours, lossy.colours)
    table = near_table(lossy.colours, 7.0)
    rows = [row[row != 255] for row in table[:16]]
    assert any(len(row) for row in rows) and (table[16:] == 255).all()
    for index, row in enumerate(rows):  # nearest first, each within the tolerance, never itself
        distance = np.linalg.norm(lossy.colours[row].astype(float) - lossy.colours[index], axis=1)
        assert index not in row and (distance <= 7.0).all() and (np.diff(distance) >= 0).all()
    exact_path = write_gif(tmp_path / "exact.gif", clip.frames, clip.fps, palette=exact, parts=1)
    lossy_path = write_gif(tmp_path / "lossy.gif", clip.frames, clip.fps, palette=lossy, parts=1)
    assert lossy_path.stat().st_size < 0.9 * exact_path.stat().st_size
    changed = 0
    for frame, got in zip(clip.frames, decode_gif(lossy_path), strict=True):
        want = _expected(exact, frame)
        opaque = want[..., 3] == 255
        assert np.array_equal(got[..., 3] == 255, opaque)  # transparency is never lossy
        error = np.linalg.norm(got[opaque, :3].astype(float) - want[opaque, :3], axis=1)
        assert error.max() <= 7.0
        changed += int((error > 0).sum())
    assert changed > 0
    with pytest.raises(ValueError, match="near: 16 bytes, expected 2048"):
        native.gif_frame(clip.frames[0], clip.frames[0].shape[1], clip.frames[0].shape[0], lossy.lookup, bytes(16))


@needs_native
def test_a_repeated_frame_is_merged_into_a_longer_delay(tmp_path):
    frames = _hard_frames()
    repeated = [frames[0], frames[3], frames[3], frames[3], frames[4], frames[3]]
    path = write_gif(tmp_path / "repeat.gif", repeated, 25.0, palette=gif_palette(frames, tolerance=0), parts=1)
    with Image.open(path) as image:
        durations = []
        for index in range(image.n_frames):
            image.seek(index)
            durations.append(image.info["duration"])
    assert durations == [40, 120, 40, 40]
    assert len(decode_gif(path)) == 4


@needs_native
def test_the_palette_size_is_chosen_for_the_clip():
    from amateur_drawings.animate.output.gif_palette import COLOUR_LADDER

    sizes = {}
    for name in ("char1", "char3"):
        clip = animate(rig_character(load_character(sample_character(name))), "dab", fps=gif_fps(25.0),
                       max_frames=60)
        sizes[name] = len(gif_palette(clip.frames).colours)
    # As measured (bench/bench_gif_size.py): grey paper and one ink take the fewest, the crayon drawing more.
    assert sizes["char1"] == COLOUR_LADDER[0] < sizes["char3"], sizes


@needs_native
def test_an_opaque_clip_is_written_as_frame_differences(tmp_path):
    from amateur_drawings.animate.render import composite

    rigged = rig_character(load_character(sample_character("char1")))
    clip = animate(rigged, "dab", fps=gif_fps(25.0), max_frames=16, max_size_px=256)
    back = np.dstack([np.full(clip.frames[0].shape[:2] + (3,), (250, 240, 220), np.uint8)])
    opaque = [np.dstack([composite(frame, back), np.full(frame.shape[:2], 255, np.uint8)]) for frame in clip.frames]
    opaque.insert(5, opaque[4].copy())  # a repeat: merged into a longer delay
    palette = gif_palette(opaque, colours=32, tolerance=0)
    path = write_gif(tmp_path / "over.gif", opaque, clip.fps, palette=palette, parts=1)
    decoded = decode_gif(path)
    assert len(decoded) == len(opaque) - 1
    shown = decoded[:5] + [decoded[4]] + decoded[5:]
    for frame, got in zip(opaque, shown, strict=True):
        assert np.array_equal(got, _expected(palette, frame))
    with Image.open(path) as image:
        sizes = []
        for index in range(image.n_frames):
            image.seek(index)
            sizes.append(image.tile[0][1])  # each image's box: after the first, only what changed
        image.seek(4)
        assert image.info["duration"] == 80
    assert sizes[0] == (0, 0, *opaque[0].shape[1::-1])
    assert all((box[2] - box[0]) * (box[3] - box[1]) < opaque[0].shape[0] * opaque[0].shape[1] for box in sizes[1:])
    # The same frames with one transparent pixel each are drawn whole: the differences are far smaller.
    holed = [frame.copy() for frame in opaque]
    for frame in holed:
        frame[0, 0, 3] = 0
    whole = write_gif(tmp_path / "whole.gif", holed, clip.fps, palette=palette, parts=1)
    assert path.stat().st_size < 0.8 * whole.stat().st_size
    streamed = tmp_path / "streamed.gif"
    with open_gif(streamed, opaque[0].shape[1::-1], clip.fps, palette) as sink:
        for frame in opaque:
            sink.write(frame)
    assert streamed.read_bytes() == path.read_bytes()


@needs_native
def test_an_opaque_clips_differences_keep_a_pixel_while_its_colour_stays_within_the_tolerance(tmp_path):
    from amateur_drawings.animate.render import composite

    rigged = rig_character(load_character(sample_character("char1")))
    clip = animate(rigged, "dab", fps=gif_fps(25.0), max_frames=16, max_size_px=256)
    back = np.full(clip.frames[0].shape[:2] + (3,), (250, 240, 220), np.uint8)
    opaque = [np.dstack([composite(frame, back), np.full(frame.shape[:2], 255, np.uint8)]) for frame in clip.frames]
    exact = gif_palette(opaque, colours=32, tolerance=0)
    lossy = gif_palette(opaque, colours=32, tolerance=7.0)
    close = lossy.close()
    assert close[:32, :32].any() and not close[:32, 32:].any() and close[255, 255] and close[255].sum() == 1
    exact_path = write_gif(tmp_path / "exact.gif", opaque, clip.fps, palette=exact, parts=1)
    lossy_path = write_gif(tmp_path / "lossy.gif", opaque, clip.fps, palette=lossy, parts=1)
    assert lossy_path.stat().st_size < 0.9 * exact_path.stat().st_size
    for frame, got in zip(opaque, decode_gif(lossy_path), strict=True):
        want = _expected(exact, frame)
        assert (got[..., 3] == 255).all()
        # Kept while within 7 levels of the shown colour, and that one within 7 of what the lossy LZW gave it.
        assert np.linalg.norm(got[..., :3].astype(float) - want[..., :3], axis=-1).max() <= 14.0
