"""`animate --out character.glb`: the rigged, textured model with its motion (glTF 2.0, output/gltf.py)."""

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pygltflib
import pytest

from amateur_drawings.animate.animation import pose, rig_character
from amateur_drawings.animate.api import animate_character_folder
from amateur_drawings.animate.character import load_character
from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.sample_data import sample_character



@pytest.fixture(scope="session")
def node_modules() -> Path:
    """tests/js/node_modules (the Khronos glTF validator, three.js; pinned by tests/js/package-lock.json), installed
    by `npm ci` on first use (once per machine, under a file lock: .ci/run installs them ahead)."""
    import real_tools

    try:
        return real_tools.ensure_npm_packages()
    except (OSError, RuntimeError, subprocess.SubprocessError) as error:
        pytest.fail(f"tests/js/node_modules: {error}")


def _accessor(document: pygltflib.GLTF2, index: int) -> np.ndarray:
    accessor = document.accessors[index]
    view = document.bufferViews[accessor.bufferView]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}[accessor.type]
    dtype = {pygltflib.FLOAT: np.float32, pygltflib.UNSIGNED_SHORT: np.uint16, pygltflib.UNSIGNED_INT: np.uint32}
    return np.frombuffer(document.binary_blob(), dtype[accessor.componentType], accessor.count * width,
                         view.byteOffset + (accessor.byteOffset or 0)).reshape(accessor.count, width)


def _skinned(document: pygltflib.GLTF2, frame: int) -> list[np.ndarray]:
    """Each primitive's vertices skinned at key ``frame`` of the animation, as a glTF viewer computes them."""
    animation = document.animations[0]
    joints = len(document.skins[0].joints)
    values = {"translation": np.zeros((joints, 3)), "rotation": np.zeros((joints, 4)), "scale": np.ones((joints, 3))}
    for channel in animation.channels:
        values[channel.target.path][channel.target.node - 2] = _accessor(
            document, animation.samplers[channel.sampler].output)[frame]
    x, y, z, w = values["rotation"].T
    rotation = np.zeros((joints, 3, 3))
    rotation[:, 0] = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1)
    rotation[:, 1] = np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1)
    rotation[:, 2] = np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)
    node = np.zeros((joints, 4, 4))
    node[:, :3, :3] = rotation * values["scale"][:, None, :]
    node[:, :3, 3], node[:, 3, 3] = values["translation"], 1.0
    inverse_bind = _accessor(document, document.skins[0].inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
    skin = node @ inverse_bind
    out = []
    for primitive in document.meshes[0].primitives:
        points = _accessor(document, primitive.attributes.POSITION)
        index, weight = _accessor(document, primitive.attributes.JOINTS_0), _accessor(document,
                                                                                      primitive.attributes.WEIGHTS_0)
        out.append(np.einsum("vk,vkij,vj->vi", weight, skin[index], np.c_[points, np.ones(len(points))])[:, :3])
    return out


@pytest.fixture(scope="module")
def char1_model(tmp_path_factory):
    folder = tmp_path_factory.mktemp("gltf")
    result = animate_character_folder(sample_character("char1"), "dab", [folder / "char1.glb"], max_frames=40)
    return result, folder / "char1.glb"


def test_the_model_plays_our_motion_through_its_skin(char1_model):
    """Linear-blend skinning of the file's mesh by its own joints and animation lands near our ARAP deformation of
    the same frames (skinning blends rigid bones where ARAP bends smoothly: bounded, not equal)."""
    result, path = char1_model
    assert result.outputs == [path] and result.frames == 40
    document = pygltflib.GLTF2().load_binary(str(path))
    assert len(document.animations[0].channels) == 3 * 16 and len(document.skins[0].joints) == 16
    assert document.images[0].mimeType == "image/png" and document.materials[0].alphaMode == "MASK"
    rigged = rig_character(load_character(sample_character("char1")))
    poses = pose(rigged, "dab", result.fps, max_frames=40)[0]
    deformed = rigged.deform(poses.joint_positions)
    unit = np.ptp(rigged.mesh.vertices[:, 1])
    origin = np.array([rigged.mesh.vertices[:, 0].mean(), rigged.mesh.vertices[:, 1].max()])
    rest = np.concatenate([_accessor(document, p.attributes.POSITION)[:, :2] for p in document.meshes[0].primitives])
    rest_px = rest * (1, -1) * unit + origin
    vertex = np.argmin(((rest_px[:, None] - rigged.mesh.vertices[None]) ** 2).sum(-1), axis=1)
    assert np.abs(rest_px - rigged.mesh.vertices[vertex]).max() < 1e-3  # every file vertex is a mesh vertex
    for frame in (0, 20, 39):
        skinned = np.concatenate(_skinned(document, frame))
        error = np.linalg.norm(skinned[:, :2] * (1, -1) * unit + origin - deformed[frame][vertex], axis=1) / unit
        assert error.mean() < 0.03 and np.percentile(error, 95) < 0.08, (frame, error.mean())
    times = _accessor(document, document.animations[0].samplers[0].input)[:, 0]
    np.testing.assert_allclose(np.diff(times), 1.0 / result.fps, rtol=1e-5)


def test_the_khronos_validator_passes_the_model(char1_model, node_modules):
    _, path = char1_model
    run = subprocess.run(["node", str(node_modules.parent / "validate_gltf.mjs"), str(path)], capture_output=True, text=True,
                         check=True, timeout=120)
    report = json.loads(run.stdout)
    assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0, report["issues"]["messages"]
    assert report["info"]["animationCount"] == 1 and report["info"]["hasSkins"]


def test_a_model_path_must_end_in_glb(tmp_path):
    from amateur_drawings.animate.output.gltf import write_gltf

    rigged = rig_character(load_character(sample_character("char2")))
    poses = pose(rigged, "dab", 25.0, max_frames=3)[0]
    with pytest.raises(AnimationError, match=r"x\.gltf: a glTF binary ends in \.glb"):
        write_gltf(tmp_path / "x.gltf", rigged, poses.joint_positions, 25.0)
    with pytest.raises(AnimationError, match="joint positions must be"):
        write_gltf(tmp_path / "x.glb", rigged, poses.joint_positions[:, :3], 25.0)
    assert not list(tmp_path.iterdir())


def test_three_js_plays_the_model_in_chromium_like_our_frame(char1_model, node_modules, browser_page, tmp_path):
    """three.js (npm) loads the GLB in Debian's Chromium and plays its animation: the screenshot at frame 20 shows
    the figure our renderer draws at frame 20 (silhouettes compared after cropping both to the figure)."""
    import functools
    import http.server
    import threading

    import cv2

    result, path = char1_model
    site = tmp_path / "site"
    site.mkdir()
    shutil.copy(node_modules.parent / "view_gltf.html", site / "view_gltf.html")
    shutil.copy(path, site / "model.glb")
    (site / "node_modules").symlink_to(node_modules)
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(site))
    handler.log_message = lambda *args: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    frame = 20
    try:
        page = browser_page
        page.set_viewport_size({"width": 400, "height": 400})
        page.goto(f"http://127.0.0.1:{server.server_port}/view_gltf.html?model=model.glb&time={frame / result.fps}"
                  "&size=400,400")
        page.wait_for_function("window.rendered || window.failure", timeout=60_000)
        assert page.evaluate("window.failure || null") is None and not page.errors, page.errors
        assert page.evaluate("window.rendered.duration") == pytest.approx(39 / result.fps, rel=1e-4)
        page.locator("canvas").screenshot(path=str(tmp_path / "three.png"))
    finally:
        server.shutdown()
    shot = cv2.cvtColor(cv2.imread(str(tmp_path / "three.png")), cv2.COLOR_BGR2RGB)
    rigged = rig_character(load_character(sample_character("char1")))
    poses = pose(rigged, "dab", result.fps, max_frames=40)[0]
    from amateur_drawings.animate.render import fit_canvas

    vertices = rigged.deform(poses.joint_positions)[frame]
    canvas = fit_canvas([vertices[None]], max_size_px=400)
    ours = rigged.renderer.render(vertices, poses.draw_order[frame], canvas)
    cv2.imwrite(str(tmp_path / "ours.png"), cv2.cvtColor(ours, cv2.COLOR_RGBA2BGRA))

    def silhouette(mask: np.ndarray) -> np.ndarray:
        rows, cols = np.nonzero(mask)
        crop = mask[rows.min():rows.max() + 1, cols.min():cols.max() + 1].astype(np.uint8)
        return cv2.resize(crop, (200, 240), interpolation=cv2.INTER_NEAREST) > 0

    theirs_mask = silhouette(np.abs(shot.astype(int) - 255).max(axis=2) > 24)
    ours_mask = silhouette(ours[..., 3] >= 128)
    iou = (theirs_mask & ours_mask).sum() / (theirs_mask | ours_mask).sum()
    assert iou > 0.8, iou
