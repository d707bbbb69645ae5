"""Rendering: the rest pose reproduces the texture; every shared character and motion renders; GIF/MP4 files."""

from __future__ import annotations

import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image

from amateur_drawings.animate.animation import animate, builtin_motions, rig_character, write_clip
from amateur_drawings.animate.character import load_character
from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.render import Canvas, gif_fps, rasterize_triangles, write_gif


@pytest.fixture(scope="module")
def rigged(shared_dir):
    return {name: rig_character(load_character(shared_dir / "characters" / name), target_vertices=300)
            for name in ("char1", "char2", "char3")}


def test_rest_pose_render_reproduces_the_texture(rigged):
    character = rigged["char1"].character
    canvas = Canvas(width=character.width, height=character.height, origin=(0.0, 0.0), scale=1.0)
    frame = rigged["char1"].renderer.render(rigged["char1"].mesh.vertices, range(9), canvas)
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
