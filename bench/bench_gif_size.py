"""GIF size against quality: our encoder, the one before, the reference's writer and gifsicle, on the same
rendered frames, with the ratios.

    python bench/bench_gif_size.py [--max-frames N] [--clip character|photo|scene ...]

Clips (the shipped real drawings): ``animate --character char1 --motion dab`` (its frames as the CLI draws them, 25
frames/s) and the reference's example scene ``--scene .../mvc/export_gif_example.yaml`` (char3, dab, 500 x 500 at the
scene's 33.3 frames/s; the reference renders the same 339 capture frames at 3 cs each and its GIF is 4.17 MB, as
quoted in the issue: its OpenGL renderer is not run here), and char1's clip over a photo (``animate --background``,
the reference's char5 photo: an opaque clip, which our writer encodes as frame differences). Encoders, one run each, this process's CPU time for each:

- ``32 colours, exact``: the palette and LZW before the rate-distortion palette size and lossy LZW (median cut +
  k-means, 32 colours), through today's writer (repeated frames merged; before that change the scene was 5.361 MB);
- ``ours``: today's ``write_gif`` defaults (the palette's size chosen for the clip, :func:`clip_colours`; lossy LZW
  of :data:`DEFAULT_TOLERANCE`; repeated frames merged);
- ``reference writer``: AnimatedDrawings' ``GIFWriter`` (``controller/video_render_controller.py``): Pillow's
  ``save(save_all=True, disposal=2, loop=0)`` of the RGBA frames (one adaptive palette per frame);
- ``gifsicle -O3`` of ``ours`` (lossless: frame differences, transparency for unchanged pixels), where ``gifsicle``
  is installed (``apt-get install gifsicle``; ``.ci/run`` installs it).

Quality: each GIF decoded by Pillow (disposal and transparency applied; a frame shown for several frame times counts
for each) against the rendered RGBA frames, both over white, on the pixels either covers: PSNR of the RGB values,
and the mean SSIM (Gaussian window 11 px, sigma 1.5, on luma) over the figure, every 5th frame.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from amateur_drawings.animate.animation import animate, rig_character  # noqa: E402
from amateur_drawings.animate.character import load_character  # noqa: E402
from amateur_drawings.animate.output.gif import gif_fps, write_gif  # noqa: E402
from amateur_drawings.animate.output.gif_palette import DEFAULT_TOLERANCE, gif_palette  # noqa: E402
from amateur_drawings.animate.render import composite  # noqa: E402
from amateur_drawings.animate.scene import load_scene, render_scene  # noqa: E402
from amateur_drawings.images.load import load_image  # noqa: E402
from amateur_drawings.sample_data import SAMPLE_DATA_DIR, sample_character  # noqa: E402


def over_white(frame: np.ndarray) -> np.ndarray:
    alpha = frame[..., 3:4].astype(np.float64) / 255.0
    return frame[..., :3] * alpha + 255.0 * (1.0 - alpha)


def decode_timed(path: Path, frame_ms: float) -> list[np.ndarray]:
    """Every frame time's picture: a GIF frame whose delay spans k frame times counts k times."""
    out = []
    with Image.open(path) as image:
        for index in range(image.n_frames):
            image.seek(index)
            frame = np.array(image.convert("RGBA"))
            out += [frame] * max(1, round(image.info.get("duration", frame_ms) / frame_ms))
    return out


def ssim(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-pixel SSIM of two greyscale float images (Wang et al. 2004's constants)."""
    c1, c2 = (0.01 * 255) ** 2, (0.03 * 255) ** 2
    blur = lambda x: cv2.GaussianBlur(x, (11, 11), 1.5)  # noqa: E731
    ma, mb = blur(a), blur(b)
    va, vb, cov = blur(a * a) - ma * ma, blur(b * b) - mb * mb, blur(a * b) - ma * mb
    return ((2 * ma * mb + c1) * (2 * cov + c2)) / ((ma * ma + mb * mb + c1) * (va + vb + c2))


def quality(rendered: list[np.ndarray], path: Path, fps: float) -> tuple[float, float]:
    decoded = decode_timed(path, 1000.0 / fps)
    if len(decoded) != len(rendered):
        raise SystemExit(f"{path}: {len(decoded)} frame times decoded, {len(rendered)} rendered")
    squared = count = 0.0
    similarity = []
    luma = np.array([0.299, 0.587, 0.114])
    for number, (ours, theirs) in enumerate(zip(rendered, decoded)):
        covered = (ours[..., 3] > 0) | (theirs[..., 3] > 0)
        if not covered.any():
            continue
        a, b = over_white(ours), over_white(theirs)
        difference = a[covered] - b[covered]
        squared += float((difference ** 2).sum())
        count += difference.size
        if number % 5 == 0:
            rows, cols = np.nonzero(covered)
            box = slice(rows.min(), rows.max() + 1), slice(cols.min(), cols.max() + 1)
            similarity.append(float(ssim(a[box] @ luma, b[box] @ luma)[covered[box]].mean()))
    return 10.0 * np.log10(255.0 ** 2 / (squared / count)), float(np.mean(similarity))


def cpu(function) -> float:
    start = time.process_time()
    function()
    return time.process_time() - start


def reference_writer(path: Path, frames: list[np.ndarray], fps: float) -> None:
    """AnimatedDrawings' GIFWriter.cleanup: Pillow images of the RGBA frames, saved as it saves them."""
    images = [Image.fromarray(frame) for frame in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000.0 / fps), disposal=2, loop=0)


#: The reference's own GIF of ``export_gif_example`` (339 frames, 500 x 500), as the issue quotes it.
REFERENCE_GIF_MB = 4.17


def gif_images(path: Path) -> int:
    with Image.open(path) as image:
        return image.n_frames


def bench_clip(name: str, frames: list[np.ndarray], fps: float, folder: Path) -> None:
    print(f"\n{name}: {len(frames)} frames of {frames[0].shape[1]}x{frames[0].shape[0]} at {fps:.2f} frames/s")
    rows = []
    before = folder / f"{name}_before.gif"
    seconds = cpu(lambda: write_gif(before, frames, fps, palette=gif_palette(frames, 32, tolerance=0), parts=1))
    rows.append(("32 colours, exact LZW (repeats merged)", before, seconds))
    ours = folder / f"{name}_ours.gif"
    palette = gif_palette(frames)
    seconds = cpu(lambda: write_gif(ours, frames, fps, palette=gif_palette(frames), parts=1))
    rows.append((f"ours: {len(palette.colours)} colours, lossy {DEFAULT_TOLERANCE:g}", ours, seconds))
    reference = folder / f"{name}_reference.gif"
    rows.append(("reference writer (Pillow, disposal 2)", reference, cpu(lambda: reference_writer(reference,
                                                                                                 frames, fps))))
    if shutil.which("gifsicle"):
        out = folder / f"{name}_ours_gifsicle.gif"
        start = os.times()
        subprocess.run(["gifsicle", "-O3", str(ours), "-o", str(out)], check=True)
        end = os.times()
        rows.append(("gifsicle -O3 of ours", out, end.children_user - start.children_user
                     + end.children_system - start.children_system))
    else:
        print("gifsicle not installed: its row is left out (apt-get install gifsicle)")
    print(f"{'encoder':<40} {'MB':>7} {'images':>6} {'PSNR dB':>8} {'SSIM':>7} {'CPU s':>6}")
    sizes = {}
    for label, path, seconds in rows:
        psnr, similarity = quality(frames, path, fps)
        sizes[label.split(":")[0].split(" (")[0]] = size = path.stat().st_size
        print(f"{label:<40} {size / 1e6:7.3f} {gif_images(path):6d} {psnr:8.2f} {similarity:7.4f} {seconds:6.2f}")
    ours_size = sizes["ours"]
    print(f"ours / 32 colours exact {ours_size / sizes['32 colours, exact LZW']:.3f}; ours / reference writer "
          f"{ours_size / sizes['reference writer']:.3f}; ours / the reference's own GIF of export_gif_example "
          f"({REFERENCE_GIF_MB} MB, 339 frames) {ours_size / 1e6 / REFERENCE_GIF_MB:.3f}"
          + (f"; gifsicle -O3 of ours / ours {sizes['gifsicle -O3 of ours'] / ours_size:.3f}"
             if "gifsicle -O3 of ours" in sizes else ""))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--max-frames", type=int, default=None, help="shorter clips (default: whole clips)")
    parser.add_argument("--clip", action="append", choices=("character", "photo", "scene"),
                        help="only these clips (repeatable; default: all three)")
    args = parser.parse_args()
    clips = set(args.clip or ("character", "photo", "scene"))
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f} on "
          f"{os.cpu_count()} cores")
    rigged = rig_character(load_character(sample_character("char1")))
    clip = animate(rigged, "dab", fps=gif_fps(25.0), max_frames=args.max_frames)
    with tempfile.TemporaryDirectory() as folder:
        if "character" in clips:
            bench_clip("char1 dab (--character)", clip.frames, clip.fps, Path(folder))
        # Over a photo (animate --background): an opaque clip, written as frame differences.
        photo = load_image(SAMPLE_DATA_DIR / "reference_photos" / "char5" / "image.png", mode="RGB")
        height, width = clip.frames[0].shape[:2]
        over = [np.dstack([composite(frame, photo), np.full((height, width), 255, np.uint8)]) for frame in clip.frames]
        del clip
        if "photo" in clips:
            bench_clip("char1 dab over a photo (--background)", over, gif_fps(25.0), Path(folder))
        del over
        if "scene" in clips:
            scene = load_scene(SAMPLE_DATA_DIR / "reference_configs" / "mvc" / "export_gif_example.yaml")
            kept = render_scene(scene, for_gif=True, max_frames=args.max_frames)
            bench_clip("export_gif_example (--scene)", kept.frames, kept.fps, Path(folder))
    print(f"\nload average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
