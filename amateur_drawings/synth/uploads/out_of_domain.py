"""Out-of-domain uploads (:data:`OUT_OF_DOMAIN_KINDS`), drawn with OpenCV: photo-like textures, natural photos, pages
of text, documents, logos, faces, printed cartoons, UI screenshots, noise, plain colours and patterns. Each
function takes a seeded generator and the long side in pixels and returns an ``(H, W, 3)`` uint8 RGB image."""

from __future__ import annotations

import cv2
import numpy as np

from amateur_drawings.synth.photo import table_texture

OUT_OF_DOMAIN_KINDS = ("photo_texture", "natural_photo", "text_page", "document", "logo", "face",
                       "printed_cartoon", "ui_screenshot", "noise", "plain_colour", "pattern")

_WORDS = ("the", "and", "drawing", "school", "homework", "page", "figure", "monday", "name", "class", "lesson",
          "picture", "story", "animal", "garden", "family", "happy", "colour", "paper", "reading")


def _size(rng: np.random.Generator, long_side_px: int) -> tuple[int, int]:
    aspect = float(rng.choice([4 / 3, 3 / 2, 1.0]))
    short = int(round(long_side_px / aspect))
    return (long_side_px, short) if rng.random() < 0.5 else (short, long_side_px)  # (width, height)


def photo_texture(rng: np.random.Generator, long_side_px: int) -> np.ndarray:
    """A photograph-like image: wood, a plain table, or blurred coloured blobs (a room, a landscape)."""
    width, height = _size(rng, long_side_px)
    choice = rng.integers(3)
    if choice < 2:
        image = table_texture(rng, "wood" if choice == 0 else "plain", (width, height))
        image = (image * 255).astype(np.uint8)
    else:
        image = np.zeros((height, width, 3), np.uint8)
        image[:] = rng.integers(30, 220, 3)
        for _ in range(int(rng.integers(4, 10))):
            center = (int(rng.integers(width)), int(rng.integers(height)))
            axes = (int(rng.integers(width // 8, width // 2)), int(rng.integers(height // 8, height // 2)))
            cv2.ellipse(image, center, axes, float(rng.uniform(0, 180)), 0, 360, rng.integers(0, 255, 3).tolist(), -1)
        image = cv2.GaussianBlur(image, (0, 0), long_side_px / 30)
    noise = rng.normal(0, 6, image.shape)
    return np.clip(image + noise, 0, 255).astype(np.uint8)


def text_page(rng: np.random.Generator, long_side_px: int) -> np.ndarray:
    """A photographed page of printed or handwritten-looking text."""
    width, height = _size(rng, long_side_px)
    image = np.full((height, width, 3), rng.integers(215, 250), np.uint8)
    scale = long_side_px / 500 * rng.uniform(0.6, 1.0)
    line_px = max(6, int(30 * scale))
    font = int(rng.choice([cv2.FONT_HERSHEY_SIMPLEX, cv2.FONT_HERSHEY_COMPLEX, cv2.FONT_HERSHEY_SCRIPT_SIMPLEX]))
    ink = rng.integers(0, 90, 3).tolist()
    for y in range(line_px, height - line_px // 2, line_px):
        x = int(width * 0.06)
        while x < width * 0.9:
            word = str(rng.choice(_WORDS))
            cv2.putText(image, word, (x, y), font, scale, ink, max(1, int(round(scale * 1.5))), cv2.LINE_AA)
            x += int(cv2.getTextSize(word + " ", font, scale, 1)[0][0])
    return image


def logo(rng: np.random.Generator, long_side_px: int) -> np.ndarray:
    """A flat-coloured logo: bold geometric shapes and a brand word on a plain background."""
    width, height = _size(rng, long_side_px)
    image = np.zeros((height, width, 3), np.uint8)
    image[:] = rng.integers(0, 255, 3)
    cx, cy, r = width // 2, int(height * 0.42), int(min(width, height) * rng.uniform(0.2, 0.32))
    colour = rng.integers(0, 255, 3).tolist()
    shape = rng.integers(3)
    if shape == 0:
        cv2.circle(image, (cx, cy), r, colour, -1, cv2.LINE_AA)
    elif shape == 1:
        cv2.rectangle(image, (cx - r, cy - r), (cx + r, cy + r), colour, -1)
    else:
        pts = np.array([[cx, cy - r], [cx + r, cy + r], [cx - r, cy + r]], np.int32)
        cv2.fillPoly(image, [pts], colour, cv2.LINE_AA)
    cv2.circle(image, (cx, cy), max(2, r // 2), image[0, 0].tolist(), -1, cv2.LINE_AA)
    word = "".join(rng.choice(list("ABCDEFGHKLMNPRSTXZ"), size=int(rng.integers(3, 7))))
    scale = width / 300
    text_w = cv2.getTextSize(word, cv2.FONT_HERSHEY_DUPLEX, scale, 2)[0][0]
    cv2.putText(image, word, (max(2, cx - text_w // 2), int(height * 0.88)), cv2.FONT_HERSHEY_DUPLEX, scale,
                colour, max(1, int(scale * 2)), cv2.LINE_AA)
    return image


def face(rng: np.random.Generator, long_side_px: int) -> np.ndarray:
    """A face filling the frame (a selfie): shaded skin, hair, eyes, mouth, blurred background."""
    width, height = _size(rng, long_side_px)
    image = np.zeros((height, width, 3), np.uint8)
    image[:] = rng.integers(40, 200, 3)
    skin = np.array([rng.uniform(150, 240), rng.uniform(100, 190), rng.uniform(70, 160)])
    cx, cy = width // 2 + int(rng.normal(0, width * 0.04)), height // 2 + int(rng.normal(0, height * 0.04))
    ax, ay = int(min(width, height) * rng.uniform(0.28, 0.36)), int(min(width, height) * rng.uniform(0.36, 0.45))
    hair = rng.integers(10, 120, 3).tolist()
    cv2.ellipse(image, (cx, cy - ay // 6), (int(ax * 1.1), int(ay * 1.05)), 0, 0, 360, hair, -1, cv2.LINE_AA)
    cv2.ellipse(image, (cx, cy), (ax, ay), 0, 0, 360, skin.tolist(), -1, cv2.LINE_AA)
    for side in (-1, 1):
        eye = (cx + side * ax // 2 - 1, cy - ay // 6)
        cv2.ellipse(image, eye, (ax // 5, ay // 10), 0, 0, 360, (245, 245, 245), -1, cv2.LINE_AA)
        cv2.circle(image, eye, max(1, ay // 14), rng.integers(20, 120, 3).tolist(), -1, cv2.LINE_AA)
    cv2.ellipse(image, (cx, cy + ay // 2), (ax // 3, ay // 9), 0, 0, 180, (150, 60, 70), -1, cv2.LINE_AA)
    cv2.line(image, (cx, cy), (cx - ax // 10, cy + ay // 4), (skin * 0.8).tolist(), 2, cv2.LINE_AA)
    shading = np.linspace(rng.uniform(0.7, 1.0), rng.uniform(1.0, 1.2), width)[None, :, None]
    image = cv2.GaussianBlur(np.clip(image * shading, 0, 255).astype(np.uint8), (0, 0), 1.2)
    return np.clip(image + rng.normal(0, 4, image.shape), 0, 255).astype(np.uint8)


def _smooth_noise(rng: np.random.Generator, width: int, height: int, cells: int) -> np.ndarray:
    """``(H, W)`` float32 in about [-1, 1]: random values on a ``cells`` grid, upsampled smoothly (clouds, hills)."""
    grid = rng.standard_normal((max(2, cells * height // max(width, height)), max(2, cells * width // max(width, height))))
    return cv2.resize(grid.astype(np.float32), (width, height), interpolation=cv2.INTER_CUBIC)


def natural_photo(rng: np.random.Generator, long_side_px: int) -> np.ndarray:
    """A photo-like outdoor or close-up scene: a sky gradient over textured ground (gravel, grass, sand, soil)
    with a few shaded objects, or a frame-filling natural texture; grey or coloured, vignetted, noisy."""
    width, height = _size(rng, long_side_px)
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    ground = rng.choice(["gravel", "grass", "sand", "soil"])
    base = {"gravel": (125, 120, 115), "grass": (70, 120, 50), "sand": (200, 180, 140), "soil": (100, 80, 60)}[ground]
    image = np.empty((height, width, 3), np.float32)
    image[:] = np.array(base, np.float32) * rng.uniform(0.7, 1.2)
    texture = np.zeros((height, width), np.float32)
    count = int(width * height / rng.uniform(20, 60))
    if ground == "grass":
        for _ in range(count // 3):
            x, y = int(rng.integers(width)), int(rng.integers(height))
            length = rng.uniform(3, 10) * long_side_px / 200
            angle = rng.normal(-np.pi / 2, 0.4)
            end = (int(x + np.cos(angle) * length), int(y + np.sin(angle) * length))
            cv2.line(texture, (x, y), end, float(rng.uniform(-60, 60)), 1, cv2.LINE_AA)
    else:
        for _ in range(count // (2 if ground == "gravel" else 6)):
            centre = (int(rng.integers(width)), int(rng.integers(height)))
            radius = max(1, int(rng.uniform(1, 4) * long_side_px / 200))
            cv2.circle(texture, centre, radius, float(rng.uniform(-70, 70)), -1, cv2.LINE_AA)
    image += texture[..., None] * rng.uniform(0.5, 1.0)
    if rng.random() < 0.6:  # a scene: sky above a horizon, the texture below
        horizon = height * rng.uniform(0.3, 0.6) + _smooth_noise(rng, width, 1, 6)[0] * height * 0.05
        sky_top, sky_low = np.array(rng.uniform([80, 120, 170], [150, 190, 250])), np.array(rng.uniform(190, 245, 3))
        t = np.clip(ys / np.maximum(horizon[None, :], 1), 0, 1)[..., None]
        sky = sky_top * (1 - t) + sky_low * t + _smooth_noise(rng, width, height, 5)[..., None] * 12
        above = (ys < horizon[None, :])[..., None]
        image = np.where(above, sky, image * (0.7 + 0.3 * (ys / height))[..., None])
        for _ in range(int(rng.integers(1, 5))):  # objects: a tree, a rock, a car, a post
            cx, cy = int(rng.integers(width)), int(rng.uniform(0.4, 0.95) * height)
            axes = (int(rng.uniform(0.04, 0.18) * width), int(rng.uniform(0.05, 0.25) * height))
            colour = rng.uniform(20, 200, 3)
            layer = np.zeros((height, width), np.float32)
            cv2.ellipse(layer, (cx, cy), axes, float(rng.uniform(0, 180)), 0, 360, 1.0, -1, cv2.LINE_AA)
            shade = 0.7 + 0.5 * np.clip((xs - cx + axes[0]) / (2 * axes[0] + 1), 0, 1)  # lit from one side
            image = image * (1 - layer[..., None]) + (colour * shade[..., None]) * layer[..., None]
    image = cv2.GaussianBlur(image, (0, 0), rng.uniform(0.3, 1.2))
    if rng.random() < 0.35:  # a grey photo (overcast, or a black-and-white print)
        image = np.repeat(image.mean(axis=2, keepdims=True), 3, axis=2)
    vignette = 1 - rng.uniform(0.1, 0.4) * (((xs - width / 2) / width) ** 2 + ((ys - height / 2) / height) ** 2) * 2
    image = image * vignette[..., None] * rng.uniform(0.7, 1.2)
    return np.clip(image + rng.normal(0, rng.uniform(3, 10), image.shape), 0, 255).astype(np.uint8)


def document(rng: np.random.Generator, long_side_px: int) -> np.ndarray:
    """A form or a printed page: a heading, ruled table cells, boxes to tick, paragraphs; flat or photographed."""
    width, height = _size(rng, long_side_px)
    image = np.full((height, width, 3), int(rng.integers(225, 256)), np.uint8)
    ink = rng.integers(0, 70, 3).tolist()
    scale = long_side_px / 600
    margin = int(width * 0.07)
    y = int(height * 0.08)
    cv2.putText(image, " ".join(rng.choice(_WORDS, 2)).upper(), (margin, y + int(20 * scale)), cv2.FONT_HERSHEY_DUPLEX,
                scale * 1.1, ink, max(1, int(2 * scale)), cv2.LINE_AA)
    y += int(45 * scale) + 4
    while y < height * 0.9:
        block = rng.integers(3)
        if block == 0:  # a table
            rows, cols = int(rng.integers(2, 6)), int(rng.integers(2, 5))
            cell_h = max(6, int(24 * scale))
            x_edges = np.linspace(margin, width - margin, cols + 1).astype(int)
            for r in range(rows + 1):
                cv2.line(image, (margin, y + r * cell_h), (width - margin, y + r * cell_h), ink, 1)
            for x in x_edges:
                cv2.line(image, (int(x), y), (int(x), y + rows * cell_h), ink, 1)
            for r in range(rows):
                for c in range(cols):
                    cv2.putText(image, str(rng.choice(_WORDS)), (int(x_edges[c]) + 3, y + r * cell_h + cell_h - 4),
                                cv2.FONT_HERSHEY_SIMPLEX, scale * 0.6, ink, 1, cv2.LINE_AA)
            y += rows * cell_h + int(20 * scale) + 4
        elif block == 1:  # tick boxes with labels
            for _ in range(int(rng.integers(2, 5))):
                side = max(4, int(12 * scale))
                cv2.rectangle(image, (margin, y), (margin + side, y + side), ink, 1)
                cv2.putText(image, " ".join(rng.choice(_WORDS, 3)), (margin + 2 * side, y + side),
                            cv2.FONT_HERSHEY_SIMPLEX, scale * 0.7, ink, 1, cv2.LINE_AA)
                y += int(side * 1.8)
        else:  # a paragraph
            for _ in range(int(rng.integers(2, 6))):
                words = " ".join(rng.choice(_WORDS, int(rng.integers(4, 9))))
                cv2.putText(image, words, (margin, y + int(12 * scale)), cv2.FONT_HERSHEY_SIMPLEX, scale * 0.7, ink, 1,
                            cv2.LINE_AA)
                y += max(6, int(20 * scale))
        y += int(10 * scale) + 2
    if rng.random() < 0.5:  # photographed: soft light gradient and noise
        shading = np.linspace(rng.uniform(0.75, 1.0), 1.0, height)[:, None, None]
        image = np.clip(image * shading + rng.normal(0, 4, image.shape), 0, 255).astype(np.uint8)
    return image


def printed_cartoon(rng: np.random.Generator, long_side_px: int) -> np.ndarray:
    """A printed or on-screen cartoon character: flat saturated fills, clean thick black outlines of even width,
    simple shading, on a flat or two-tone background (what the paper's reviewers excluded as not freehand)."""
    width, height = _size(rng, long_side_px)
    image = np.zeros((height, width, 3), np.uint8)
    image[:] = rng.integers(150, 256, 3) if rng.random() < 0.7 else 255
    if rng.random() < 0.5:
        image[int(height * rng.uniform(0.6, 0.85)):] = rng.integers(60, 230, 3)
    outline = max(2, int(long_side_px / rng.uniform(60, 110)))
    unit = min(width, height) * rng.uniform(0.18, 0.26)
    cx, cy = width / 2 + rng.normal(0, width * 0.05), height * rng.uniform(0.3, 0.4)
    palette = [tuple(int(v) for v in rng.integers(0, 256, 3)) for _ in range(4)]
    skin = tuple(int(v) for v in rng.uniform([200, 150, 110], [255, 220, 190]))

    def shape(draw, colour):
        draw(colour, -1)
        draw((0, 0, 0), outline)

    body_top, body_h = cy + unit * 0.9, unit * 1.6
    for side in (-1, 1):  # legs, arms (drawn under the body)
        shape(lambda c, t: cv2.rectangle(image, (int(cx + side * unit * 0.45 - unit * 0.2), int(body_top + body_h * 0.8)),
                                         (int(cx + side * unit * 0.45 + unit * 0.2), int(body_top + body_h + unit)), c, t),
              palette[1])
        start = np.array([cx + side * unit * 0.6, body_top + unit * 0.3])
        end = start + np.array([side * unit * rng.uniform(0.6, 1.0), rng.uniform(-0.8, 0.8) * unit])
        cv2.line(image, tuple(start.astype(int)), tuple(end.astype(int)), (0, 0, 0), int(unit * 0.35) + 2 * outline)
        cv2.line(image, tuple(start.astype(int)), tuple(end.astype(int)), palette[2], int(unit * 0.35))
        shape(lambda c, t: cv2.circle(image, tuple(end.astype(int)), int(unit * 0.22), c, t, cv2.LINE_AA), skin)
    shape(lambda c, t: cv2.ellipse(image, (int(cx), int(body_top + body_h / 2)), (int(unit * 0.75), int(body_h / 2)), 0,
                                   0, 360, c, t, cv2.LINE_AA), palette[0])
    shape(lambda c, t: cv2.circle(image, (int(cx), int(cy)), int(unit), c, t, cv2.LINE_AA), skin)
    for side in (-1, 1):  # big cartoon eyes with highlights
        eye = (int(cx + side * unit * 0.35), int(cy - unit * 0.1))
        shape(lambda c, t: cv2.ellipse(image, eye, (int(unit * 0.22), int(unit * 0.3)), 0, 0, 360, c, t, cv2.LINE_AA),
              (255, 255, 255))
        cv2.circle(image, (eye[0], eye[1] + int(unit * 0.06)), int(unit * 0.12), (20, 20, 20), -1, cv2.LINE_AA)
        cv2.circle(image, (eye[0] + int(unit * 0.04), eye[1]), max(1, int(unit * 0.04)), (255, 255, 255), -1, cv2.LINE_AA)
    cv2.ellipse(image, (int(cx), int(cy + unit * 0.45)), (int(unit * 0.35), int(unit * 0.18)), 0, 0, 180, (0, 0, 0),
                outline, cv2.LINE_AA)
    if rng.random() < 0.6:  # a title in a bold font (a printed page, a sticker, a screenshot of a show)
        word = "".join(rng.choice(list("ABCDEFGHKLMNOPRSTUWXYZ"), size=int(rng.integers(4, 8))))
        scale = width / 260
        cv2.putText(image, word, (int(width * 0.08), int(height * 0.1) + 10), cv2.FONT_HERSHEY_DUPLEX, scale,
                    palette[3], max(2, int(scale * 3)), cv2.LINE_AA)
    if rng.random() < 0.4:  # a phone photo of the printed page
        image = cv2.GaussianBlur(image, (0, 0), 0.8)
        image = np.clip(image * rng.uniform(0.8, 1.05) + rng.normal(0, 4, image.shape), 0, 255).astype(np.uint8)
    return image


def ui_screenshot(rng: np.random.Generator, long_side_px: int) -> np.ndarray:
    """A screenshot of an app or a web page: a title bar, a toolbar, panels, buttons, lines of text, icons; crisp
    and noise-free."""
    width, height = _size(rng, long_side_px)
    dark = rng.random() < 0.3
    image = np.full((height, width, 3), 30 if dark else int(rng.integers(235, 256)), np.uint8)
    text = (220, 220, 220) if dark else (40, 40, 40)
    accent = tuple(int(v) for v in rng.integers(0, 256, 3))
    bar = max(6, int(height * rng.uniform(0.05, 0.09)))
    cv2.rectangle(image, (0, 0), (width, bar), accent, -1)
    scale = long_side_px / 700
    cv2.putText(image, " ".join(rng.choice(_WORDS, 2)), (8, int(bar * 0.7)), cv2.FONT_HERSHEY_SIMPLEX, scale,
                (255, 255, 255), 1, cv2.LINE_AA)
    side = int(width * rng.uniform(0.18, 0.3)) if rng.random() < 0.6 else 0
    if side:
        cv2.rectangle(image, (0, bar), (side, height), (50, 50, 55) if dark else (225, 228, 232), -1)
        for y in range(bar + 10, height - 10, max(8, int(26 * scale))):
            cv2.circle(image, (10, y), max(2, int(5 * scale)), accent, -1, cv2.LINE_AA)
            cv2.putText(image, str(rng.choice(_WORDS)), (20, y + 3), cv2.FONT_HERSHEY_SIMPLEX, scale * 0.8, text, 1,
                        cv2.LINE_AA)
    y = bar + 10
    while y < height - 10:
        choice = rng.integers(3)
        if choice == 0:  # buttons
            x = side + 10
            for _ in range(int(rng.integers(1, 4))):
                w = int(rng.uniform(0.1, 0.2) * width)
                colour = accent if rng.random() < 0.5 else (200, 200, 205)
                cv2.rectangle(image, (x, y), (x + w, y + max(5, int(22 * scale))), colour, -1)
                x += w + 8
            y += max(8, int(34 * scale))
        elif choice == 1:  # a card with a picture placeholder
            h = int(rng.uniform(0.1, 0.25) * height)
            cv2.rectangle(image, (side + 10, y), (width - 10, y + h), (60, 60, 66) if dark else (245, 246, 248), -1)
            cv2.rectangle(image, (side + 10, y), (width - 10, y + h), (120, 120, 125), 1)
            cv2.rectangle(image, (side + 16, y + 6), (side + 16 + h - 12, y + h - 6), tuple(int(v) for v in
                          rng.integers(0, 256, 3)), -1)
            y += h + 8
        else:  # lines of text
            for _ in range(int(rng.integers(1, 4))):
                cv2.putText(image, " ".join(rng.choice(_WORDS, int(rng.integers(3, 8)))), (side + 12, y + 10),
                            cv2.FONT_HERSHEY_SIMPLEX, scale * 0.8, text, 1, cv2.LINE_AA)
                y += max(6, int(20 * scale))
    return image


def noise_image(rng: np.random.Generator, long_side_px: int) -> np.ndarray:
    """Sensor noise, coloured static or blotchy noise (an empty camera frame, a pocket photo)."""
    width, height = _size(rng, long_side_px)
    kind = rng.integers(3)
    if kind == 0:
        image = rng.normal(rng.uniform(20, 200), rng.uniform(10, 60), (height, width, 1)).repeat(3, axis=2)
    elif kind == 1:
        image = rng.uniform(0, 255, (height, width, 3))
    else:
        image = np.stack([_smooth_noise(rng, width, height, int(rng.integers(4, 30))) for _ in range(3)], axis=2)
        image = 128 + image * rng.uniform(30, 80)
    return np.clip(image + rng.normal(0, 5, image.shape), 0, 255).astype(np.uint8)


def plain_colour(rng: np.random.Generator, long_side_px: int) -> np.ndarray:
    """A frame of one colour (a wall, a sheet of coloured paper, a covered lens), unevenly lit."""
    width, height = _size(rng, long_side_px)
    colour = rng.integers(0, 256, 3).astype(np.float32)
    light = 1 + _smooth_noise(rng, width, height, 3)[..., None] * rng.uniform(0.02, 0.12)
    return np.clip(colour * light + rng.normal(0, 3, (height, width, 3)), 0, 255).astype(np.uint8)


def pattern(rng: np.random.Generator, long_side_px: int) -> np.ndarray:
    """A repeating pattern: stripes, a checkerboard, dots or a tiled fabric."""
    width, height = _size(rng, long_side_px)
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    period = rng.uniform(0.03, 0.15) * long_side_px
    angle = rng.uniform(0, np.pi)
    u = (xs * np.cos(angle) + ys * np.sin(angle)) / period
    v = (-xs * np.sin(angle) + ys * np.cos(angle)) / period
    kind = rng.integers(3)
    if kind == 0:
        mask = (np.floor(u) % 2).astype(np.float32)
    elif kind == 1:
        mask = ((np.floor(u) + np.floor(v)) % 2).astype(np.float32)
    else:
        mask = (((u % 1) - 0.5) ** 2 + ((v % 1) - 0.5) ** 2 < 0.08).astype(np.float32)
    first, second = rng.integers(0, 256, 3).astype(np.float32), rng.integers(0, 256, 3).astype(np.float32)
    image = first * (1 - mask[..., None]) + second * mask[..., None]
    image = cv2.GaussianBlur(image, (0, 0), rng.uniform(0.5, 1.5))
    return np.clip(image + rng.normal(0, 4, image.shape), 0, 255).astype(np.uint8)


OUT_OF_DOMAIN_IMAGES = {"photo_texture": photo_texture, "natural_photo": natural_photo, "text_page": text_page,
                        "document": document, "logo": logo, "face": face, "printed_cartoon": printed_cartoon,
                        "ui_screenshot": ui_screenshot, "noise": noise_image, "plain_colour": plain_colour,
                        "pattern": pattern}
