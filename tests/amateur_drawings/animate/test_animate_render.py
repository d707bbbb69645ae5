"""Rendering: the rest pose reproduces the texture; every shared character and motion renders; GIF/MP4 files."""

from __future__ import annotations

import cv2
import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image

from amateur_drawings.animate.animation import animate, builtin_motions, rig_character, write_clip
from amateur_drawings.animate.character import load_character
from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.native import native
from amateur_drawings.animate.output.gif import gif_fps, write_gif
from amateur_drawings.animate.render import Canvas, rasterize_triangles


@pytest.fixture(scope="module")
def rigged(sample_data_dir):
    return {name: rig_character(load_character(sample_data_dir / "characters" / name), target_vertices=300)
            for name in ("char1", "char2", "char3")}


def test_rest_pose_render_reproduces_the_texture(rigged):
    character = rigged["char1"].character
    canvas = Canvas(width=character.width, height=character.height, origin=(0.0, 0.0), scale=1.0)
    frame = rigged["char1"].renderer.render(rigged["char1"].mesh.vertices, range(len(character.skeleton.names)), canvas)
    figure = character.mask & (frame[..., 3] > 0)
    assert figure.sum() > 0.97 * character.mask.sum()
    difference = np.abs(frame[..., :3].astype(int) - character.texture[..., :3].astype(int)).max(axis=2)
    assert np.median(difference[figure]) <= 1 and (difference[figure] > 40).mean() < 0.02
    assert (frame[..., 3][~character.mask] == 0).mean() > 0.99


def test_later_triangles_cover_earlier_ones():
    square = np.array([[[0, 0], [9, 0], [0, 9]], [[0, 0], [9, 0], [0, 9]]], dtype=float)
    ids = rasterize_triangles(square, 10, 10)
    assert ids[1, 1] == 1 and ids[9, 9] == -1


@pytest.mark.parametrize("motion", sorted(builtin_motions()))
@pytest.mark.parametrize("name", ["char1", "char2", "char3"])
def test_every_shared_character_and_motion_renders(rigged, motion, name):
    clip = animate(rigged[name], motion, fps=10, max_frames=3, max_size_px=160)
    assert len(clip.frames) == 3
    for frame in clip.frames:
        assert frame.shape[2] == 4 and max(frame.shape[:2]) <= 162
        assert (frame[..., 3] > 0).mean() > 0.02  # the figure is on screen


def test_gif_and_mp4_files(rigged, tmp_path):
    fps = gif_fps(30.0)
    assert fps == pytest.approx(100 / 3)
    clip = animate(rigged["char2"], "jumping", fps=fps, max_frames=6, max_size_px=120)
    gif, mp4 = write_clip(clip, [tmp_path / "a.gif", tmp_path / "a.mp4"])
    with Image.open(gif) as image:
        assert image.n_frames == 6 and image.info["duration"] == 30 and image.info.get("transparency") == 255
        image.seek(0)
        rgba = np.array(image.convert("RGBA"))
        assert (rgba[..., 3] == 0).any() and (rgba[..., 3] == 255).any()
    reader = imageio_ffmpeg.read_frames(str(mp4))
    meta = next(reader)
    frames = list(reader)
    assert len(frames) == 6 and tuple(meta["size"]) == clip.frames[0].shape[1::-1]
    with pytest.raises(AnimationError, match="cannot play at 30"):
        write_gif(tmp_path / "b.gif", clip.frames, 30.0)


def test_side_by_side_comparison(rigged):
    clip = animate(rigged["char1"], "zombie", fps=10, max_frames=2, projection="compare", max_size_px=300)
    assert len(clip.retargeted) == 2
    assert clip.retargeted[0].planes["legs"] == "sagittal"
    assert clip.frames[0].shape[1] > clip.frames[0].shape[0]


def test_long_walks_pan_the_camera_and_short_clips_keep_it_fixed(rigged):
    walk = animate(rigged["char1"], "zombie", fps=5, max_size_px=200)  # 26 s: the path is many figures wide
    assert walk.camera == "follow" and walk.frames[0].shape[0] > 150
    short = animate(rigged["char1"], "zombie", fps=5, max_frames=3, max_size_px=200)
    assert short.camera == "fixed"
    with pytest.raises(AnimationError, match="camera must be"):
        animate(rigged["char1"], "zombie", fps=5, max_frames=2, camera="orbit")


def test_background_image_shows_behind_the_figure(rigged, tmp_path):
    clip = animate(rigged["char2"], "dab", fps=10, max_frames=2, max_size_px=120)
    background = np.zeros((50, 50, 3), np.uint8)
    background[..., 1] = 200
    (gif,) = write_clip(clip, [tmp_path / "over.gif"], background=background)
    with Image.open(gif) as image:
        rgb = np.array(image.convert("RGB"))
    assert (rgb[0, 0] == (0, 200, 0)).all()


def test_span_rasteriser_agrees_with_one_fill_per_triangle(rigged):
    from amateur_drawings.animate.render import rasterize_triangles_reference, triangle_spans

    mesh = rigged["char1"].mesh
    corners = (mesh.vertices * 0.7 + 3.0)[mesh.triangles]  # sub-pixel positions, not on the texture's grid
    width, height = (int(v) + 8 for v in corners.reshape(-1, 2).max(axis=0))
    ours, reference = rasterize_triangles(corners, width, height), rasterize_triangles_reference(corners, width, height)
    covered = (ours >= 0) | (reference >= 0)
    assert ((ours >= 0) == (reference >= 0))[covered].mean() > 0.98  # the same figure, edge pixels aside
    inside = (ours >= 0) & (reference >= 0)
    # The same triangle owns almost every pixel; elsewhere a neighbour sharing the edge does.
    assert (ours == reference)[inside].mean() > 0.85
    # A mesh without holes leaves none: every pixel centre inside the figure's outline is covered.
    mask = np.zeros((height, width), np.uint8)
    for triangle in corners:
        cv2.fillConvexPoly(mask, np.round(triangle * 16).astype(np.int32), 1, cv2.LINE_8, 4)
    eroded = cv2.erode(mask, np.ones((3, 3), np.uint8)) > 0
    assert (ours[eroded] >= 0).all()
    pixels, owner = triangle_spans(corners, width, height)
    assert np.all(np.diff(owner) >= 0) and pixels.min() >= 0 and pixels.max() < width * height


def test_degenerate_and_off_canvas_triangles():
    flat = np.array([[[2.0, 3.0], [8.0, 3.0], [5.0, 3.0]]])  # all corners on one row
    ids = rasterize_triangles(flat, 10, 10)
    assert (ids[3, 2:9] == 0).all() and (ids[[2, 4]] == -1).all()
    outside = np.array([[[-30.0, -30.0], [-20.0, -30.0], [-30.0, -20.0]], [[50.0, 50.0], [60.0, 50.0], [50.0, 60.0]]])
    assert (rasterize_triangles(outside, 10, 10) == -1).all()
    assert (rasterize_triangles(np.zeros((0, 3, 2)), 4, 4) == -1).all()


def test_composite_is_the_exact_integer_blend():
    from amateur_drawings.animate.render import composite

    rng = np.random.default_rng(0)
    frame = rng.integers(0, 256, (30, 40, 4), dtype=np.uint8)
    frame[:5] = 0  # a transparent band: outside the figure's box
    background = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
    for back in ((255, 255, 255), (10, 200, 30), background):
        under = np.broadcast_to(np.asarray(back, np.uint16), frame.shape[:2] + (3,))
        alpha = frame[..., 3:4].astype(np.uint16)
        expected = (frame[..., :3] * alpha + under * (255 - alpha) + 127) // 255
        np.testing.assert_array_equal(composite(frame, back), expected)


def _reference_render(renderer, vertices, draw_order, canvas):
    """A frame the obvious way: an id buffer from one ``cv2.fillConvexPoly`` per triangle, each covered pixel
    mapped through its triangle's affine, the texture sampled over the figure's whole box."""
    from amateur_drawings.animate.render import _affines, rasterize_triangles_reference

    frame = np.zeros((canvas.height, canvas.width, 4), np.uint8)
    screen = ((np.asarray(vertices, dtype=np.float64) - canvas.origin) * canvas.scale).astype(np.float32)
    corners_of, texture_x, texture_y = renderer._ordered(draw_order)
    xs, ys = screen[:, 0].take(corners_of), screen[:, 1].take(corners_of)
    affines, valid = _affines(xs, ys, texture_x, texture_y)
    triangles = np.stack([xs[:, valid].T, ys[:, valid].T], axis=-1)
    ids = rasterize_triangles_reference(triangles, canvas.width, canvas.height).ravel()
    covered = np.flatnonzero(ids >= 0)
    y, x = np.divmod(covered, canvas.width)
    a00, a01, b0, a10, a11, b1 = (row[valid].take(ids[covered]) for row in affines)
    maps = np.full((2, canvas.height * canvas.width), -64.0, np.float32)
    maps[0, covered], maps[1, covered] = a00 * x + a01 * y + b0, a10 * x + a11 * y + b1
    return cv2.remap(renderer.texture, maps[0].reshape(frame.shape[:2]), maps[1].reshape(frame.shape[:2]),
                     cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0, 0))


def test_render_agrees_with_an_id_buffer_render_on_overlapping_parts(rigged):
    """The compact, span-ordered renderer against the obvious one, on frames whose limbs cross the body (the draw
    order decides which part is on top, so a wrong write order shows as a part drawn under the other)."""
    from amateur_drawings.animate.render import fit_canvas
    from amateur_drawings.animate.retarget import prepare_motion, resample_indices, retarget
    from amateur_drawings.animate.retarget_config import config_for_motion
    from amateur_drawings.animate.bvh import load_bvh

    item = rigged["char1"]
    motion = load_bvh(builtin_motions()["zombie"])
    indices = resample_indices(motion.num_frames, motion.frame_time_s, 25.0, 60)[::12]
    result = retarget(prepare_motion(motion, config_for_motion(motion)), item.character.skeleton, "twisted", "auto",
                      indices)
    vertices = item.deform(result.joint_positions)
    canvas = fit_canvas([vertices], max_size_px=300)
    for f in range(len(indices)):
        ours = item.renderer.render(vertices[f], result.draw_order[f], canvas)
        reference = _reference_render(item.renderer, vertices[f], result.draw_order[f], canvas)
        figure = (ours[..., 3] > 0) | (reference[..., 3] > 0)
        differ = np.abs(ours.astype(int) - reference).max(axis=2) > 8
        assert differ[figure].mean() < 0.02  # outline pixels (coverage rules differ by a fraction of a pixel)
        # Inside the figure only where one part's outline crosses another (which triangle owns a pixel on a
        # crossing edge differs between the two coverage rules): a few pixels of a thousand.
        inner = cv2.erode((ours[..., 3] == 255).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        assert differ[inner].mean() < 0.005


def test_texture_coordinates_follow_the_id_buffer():
    """Where triangles overlap, the later one's texture coordinate is kept: the same owner as the id buffer."""
    from amateur_drawings.animate.render import _affines, texture_coordinates

    rng = np.random.default_rng(3)
    centres = rng.uniform(5, 45, (300, 1, 2))
    triangles = (centres + rng.uniform(-6, 6, (300, 3, 2))).astype(np.float32)  # many overlaps
    # Texture corners: each triangle its own distinct place, so a coordinate tells which triangle wrote it.
    texture = (np.arange(300)[:, None, None] * np.array([7.0, 0.0]) + rng.uniform(0, 3, (300, 3, 2))).astype(np.float32)
    affines, valid = _affines(triangles[:, :, 0].T, triangles[:, :, 1].T, texture[:, :, 0].T, texture[:, :, 1].T)
    triangles, texture, affines = triangles[valid], texture[valid], affines[:, valid]
    ids = rasterize_triangles(triangles, 50, 50)
    coordinates = texture_coordinates(triangles, affines, 50, 50)
    covered = ids >= 0
    assert covered.mean() > 0.5
    y, x = np.nonzero(covered)
    owner = ids[covered]
    expected_u = affines[0, owner] * x + affines[1, owner] * y + affines[2, owner]
    np.testing.assert_allclose(coordinates[covered][:, 0], expected_u, atol=1e-2)
    assert (coordinates[~covered] < -10).all()


def test_gif_frames_decode_to_the_quantised_frames(rigged, tmp_path):
    from amateur_drawings.animate.output.gif_palette import gif_palette

    clip = animate(rigged["char3"], "wave_hello", fps=gif_fps(25.0), max_frames=8, max_size_px=150)
    (gif,) = write_clip(clip, [tmp_path / "wave.gif"])
    palette = gif_palette(clip.frames)  # the palette write_clip picks
    with Image.open(gif) as image:
        assert image.n_frames == 8 and image.info["loop"] == 0 and image.info["transparency"] == 255
        for index, frame in enumerate(clip.frames):
            image.seek(index)
            decoded = np.array(image.convert("RGBA"))
            quantised = palette.indices(frame)
            opaque = quantised != 255
            np.testing.assert_array_equal(decoded[..., 3] == 255, opaque)
            np.testing.assert_array_equal(decoded[opaque][:, :3], palette.colours[quantised[opaque]])
            # The palette is close to the frame's colours on the figure.
            assert np.abs(decoded[opaque][:, :3].astype(int) - frame[opaque][:, :3]).mean() < 6
    # A palette given (e.g. shared by several clips) is the one used.
    again = write_gif(tmp_path / "again.gif", clip.frames, clip.fps, palette=palette)
    assert again.read_bytes() == gif.read_bytes()


def test_gif_palette_lookup_is_the_nearest_colour_of_each_cell():
    from amateur_drawings.animate.output.gif_palette import gif_palette

    rng = np.random.default_rng(0)
    frame = rng.integers(0, 256, (40, 50, 4), dtype=np.uint8)
    frame[..., 3] = np.where(rng.random((40, 50)) < 0.3, 0, 255)
    palette = gif_palette([frame], colours=16)
    indices = palette.indices(frame)
    opaque = frame[..., 3] >= 128
    assert (indices[~opaque] == 255).all() and (indices[opaque] < len(palette.colours)).all()
    cell_centres = (frame[opaque][:, :3].astype(np.int64) >> 3) * 8 + 4
    distances = ((cell_centres[:, None, :] - palette.colours[None].astype(np.int64)) ** 2).sum(axis=2)
    chosen = distances[np.arange(len(distances)), indices[opaque]]
    np.testing.assert_array_equal(chosen, distances.min(axis=1))


def test_opaque_rgb_is_every_opaque_pixels_colour_in_row_order():
    from amateur_drawings.animate.output.gif_palette import opaque_rgb

    rng = np.random.default_rng(1)
    frame = rng.integers(0, 256, (33, 47, 4), dtype=np.uint8)
    for view in (frame, frame[:, 3:40]):  # a contiguous frame and a strided view of one
        np.testing.assert_array_equal(opaque_rgb(view), view[..., :3][view[..., 3] >= 128])
    assert opaque_rgb(np.zeros((4, 5, 4), np.uint8)).shape == (0, 3)


def test_refined_palette_quantises_a_real_drawing_closer_than_median_cut(rigged):
    """The k-means steps lower the error of the clip's own pixels against the median cut they start from."""
    from amateur_drawings.animate.output.gif_palette import gif_palette

    clip = animate(rigged["char3"], "dab", fps=gif_fps(25.0), max_frames=16, max_size_px=200)

    def error(palette) -> float:
        frames = [f for f in clip.frames]
        opaque = [f[..., 3] >= 128 for f in frames]
        shown = [palette.colours[palette.indices(f)[m]].astype(float) for f, m in zip(frames, opaque)]
        return float(np.mean(np.concatenate([((s - f[m][:, :3]) ** 2).sum(1) for s, f, m in
                                             zip(shown, frames, opaque)])))

    median_cut, refined = gif_palette(clip.frames, 32, refine_steps=0), gif_palette(clip.frames, 32)
    assert len(refined.colours) == 32
    assert error(refined) < 0.8 * error(median_cut)


def test_frames_of_another_size_are_refused(tmp_path):
    from amateur_drawings.animate.output.mp4 import write_mp4

    frames = [np.zeros((20, 30, 4), np.uint8), np.zeros((22, 30, 4), np.uint8)]
    frames[0][5:10, 5:10] = 255
    writers = ((lambda p: write_gif(p, frames, 25.0), "x.gif"), (lambda p: write_mp4(p, frames, 25.0), "x.mp4"))
    for writer, name in writers:
        with pytest.raises(AnimationError, match="frame 1 is 30x22, the clip 30x20"):
            writer(tmp_path / name)
        assert not (tmp_path / name).exists()


@pytest.mark.parametrize("encoder", ["ffmpeg"] + (["c"] if native is not None else []))  # the C one where built
def test_gif_encoded_in_parts_decodes_to_the_same_frames(rigged, tmp_path, encoder, monkeypatch):
    from amateur_drawings.animate.output import gif
    from amateur_drawings.animate.output.gif import _gif_blocks
    from amateur_drawings.animate.output.gif_palette import gif_palette

    if encoder == "ffmpeg":  # parts: ffmpeg processes, spliced
        monkeypatch.setattr(gif, "native", None)

    clip = animate(rigged["char1"], "dab", fps=gif_fps(25.0), max_frames=9, max_size_px=160)
    # An empty frame in the middle and at a part's start: nothing of the frame before may show through.
    frames = clip.frames[:4] + [np.zeros_like(clip.frames[0])] + clip.frames[4:]
    palette = gif_palette(frames, 64)
    whole = write_gif(tmp_path / "whole.gif", frames, clip.fps, palette=palette, parts=1)
    split = write_gif(tmp_path / "split.gif", frames, clip.fps, palette=palette, parts=3)
    assert len(_gif_blocks(split.read_bytes(), "split.gif")[1]) == len(frames)
    assert not list(tmp_path.glob(".*"))  # the parts' files are gone
    with Image.open(whole) as a, Image.open(split) as b:
        assert a.n_frames == b.n_frames == len(frames)
        for index in range(len(frames)):
            a.seek(index)
            b.seek(index)
            assert a.info["duration"] == b.info["duration"] == 40 and b.info["loop"] == 0
            decoded = np.array(b.convert("RGBA"))
            np.testing.assert_array_equal(np.array(a.convert("RGBA")), decoded)
            assert (decoded[..., 3] > 0).any() == (index != 4)
    with pytest.raises(AnimationError, match="x.gif: ffmpeg did not write a GIF"):
        _gif_blocks(b"PNG...", "x.gif")
    with pytest.raises(AnimationError, match="truncated"):
        _gif_blocks(split.read_bytes()[:-200], "x.gif")
    with pytest.raises(AnimationError, match="truncated"):
        _gif_blocks(split.read_bytes()[:-1], "x.gif")  # no trailer


def test_a_gif_is_split_only_where_a_second_core_is_idle(monkeypatch):
    from amateur_drawings.animate.output import gif

    monkeypatch.setattr(gif.os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    for load, frames, parts in ((0.3, 282, 2), (0.3, 150, 1), (6.0, 282, 1)):
        monkeypatch.setattr(gif.os, "getloadavg", lambda load=load: (load, load, load))
        assert gif._gif_parts(frames) == parts
    monkeypatch.setattr(gif.os, "sched_getaffinity", lambda pid: {0}, raising=False)
    monkeypatch.setattr(gif.os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert gif._gif_parts(1000) == 1


def test_streamed_outputs_are_the_files_written_from_the_finished_clip(rigged, tmp_path):
    from amateur_drawings.animate.animation import animate_to

    options = dict(fps=gif_fps(25.0), max_frames=12, max_size_px=120)
    background = np.zeros((40, 40, 3), np.uint8)
    background[..., 2] = 180
    for name, extra, back in (("plain", {}, None), ("compare", {"projection": "compare"}, None),
                              ("over", {}, background)):
        timings: dict[str, float] = {}
        clip, written = animate_to(rigged["char2"], "jumping", [tmp_path / f"{name}.gif", tmp_path / f"{name}.mp4"],
                                   back, timings_s=timings, **options, **extra)
        finished = animate(rigged["char2"], "jumping", **options, **extra)
        assert len(clip.frames) == 12 and all(np.array_equal(a, b) for a, b in zip(clip.frames, finished.frames))
        assert list(timings) == ["retarget, ARAP, palette frames", "render+encode"] and min(timings.values()) > 0
        reference = write_clip(finished, [tmp_path / f"{name}_ref.gif", tmp_path / f"{name}_ref.mp4"], back)
        assert written[0].read_bytes() == reference[0].read_bytes()  # same palette, same indices, same encoder
        streamed, whole = (list(imageio_ffmpeg.read_frames(str(path)))[1:] for path in (written[1], reference[1]))
        assert len(streamed) == len(whole) == 12
        assert max(np.abs(np.frombuffer(a, np.uint8).astype(int) - np.frombuffer(b, np.uint8)).mean()
                   for a, b in zip(streamed, whole)) < 1.0
    assert not list(tmp_path.glob(".*"))  # no temporaries left


def test_a_failing_stream_raises_naming_the_file_and_leaves_nothing(rigged, tmp_path):
    from amateur_drawings.animate.output.gif import open_gif
    from amateur_drawings.animate.output.gif_palette import gif_palette

    clip = animate(rigged["char1"], "dab", fps=gif_fps(25.0), max_frames=3, max_size_px=120)
    height, width = clip.frames[0].shape[:2]
    with pytest.raises(AnimationError, match=r"bad\.gif: frame 1 is"):
        with open_gif(tmp_path / "bad.gif", (width, height), clip.fps, gif_palette(clip.frames)) as sink:
            sink.write(clip.frames[0])
            sink.write(clip.frames[1][:-2])
            for _ in range(20):  # the feeding thread reports the error to a later write or to close
                sink.write(clip.frames[2])
    assert not list(tmp_path.iterdir())
    with pytest.raises(AnimationError, match="cannot play at 30"):
        open_gif(tmp_path / "b.gif", (width, height), 30.0, gif_palette(clip.frames))
    with pytest.raises(AnimationError, match="must end in .gif or .mp4"):
        from amateur_drawings.animate.animation import animate_to
        animate_to(rigged["char1"], "dab", [tmp_path / "x.avi"])
    assert not list(tmp_path.iterdir())
