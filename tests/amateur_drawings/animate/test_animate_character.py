"""Character folders (reference format), the rig from COCO keypoints, the mesh and ARAP."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest
import yaml

from amateur_drawings.animate.arap import ArapDeformer
from amateur_drawings.animate.character import (
    character_from_coco, character_from_keypoints, load_character, save_character,
)
from amateur_drawings.animate.errors import CharacterError
from amateur_drawings.animate.mesh import build_mesh
from amateur_drawings.animate.rig import JOINT_NAMES, skeleton_from_keypoints
from amateur_drawings.coco import CocoDataset
from amateur_drawings.coco.schema import KEYPOINT_NAMES


@pytest.fixture(scope="module")
def char1(sample_data_dir):
    return load_character(sample_data_dir / "characters" / "char1")


def figure_keypoints() -> np.ndarray:
    """COCO keypoints of a standing figure in a 200 x 300 image."""
    points = {
        "nose": (100, 40), "left_eye": (105, 35), "right_eye": (95, 35), "left_ear": (110, 40), "right_ear": (90, 40),
        "left_shoulder": (130, 80), "right_shoulder": (70, 80), "left_elbow": (150, 120), "right_elbow": (50, 120),
        "left_wrist": (160, 160), "right_wrist": (40, 160), "left_hip": (120, 170), "right_hip": (80, 170),
        "left_knee": (125, 220), "right_knee": (75, 220), "left_ankle": (128, 270), "right_ankle": (72, 270),
    }
    return np.array([[*points[name], 2] for name in KEYPOINT_NAMES], dtype=float)


def figure_mask(keypoints: np.ndarray, shape=(300, 200)) -> np.ndarray:
    mask = np.zeros(shape, np.uint8)
    skeleton = skeleton_from_keypoints(keypoints)
    for parent, child in skeleton.bones():
        a, b = skeleton.positions[parent], skeleton.positions[child]
        cv2.line(mask, tuple(int(v) for v in a), tuple(int(v) for v in b), 255, 18)
    cv2.circle(mask, (100, 40), 25, 255, -1)
    return mask > 0


def test_shared_characters_load(sample_data_dir):
    folders = sorted(folder for folder in (sample_data_dir / "characters").iterdir() if folder.is_dir())
    assert [folder.name for folder in folders] == ["char1", "char2", "char3"]  # an empty folder must not pass
    for folder in folders:
        character = load_character(folder)
        config = yaml.safe_load((folder / "char_cfg.yaml").read_text())
        assert (character.width, character.height) == (config["width"], config["height"])
        assert set(JOINT_NAMES) <= set(character.skeleton.names)
        assert character.texture.shape == (config["height"], config["width"], 4) and character.mask.any()


def test_save_then_load_round_trips_in_the_reference_format(char1, tmp_path):
    save_character(char1, tmp_path / "copy")
    config = yaml.safe_load((tmp_path / "copy" / "char_cfg.yaml").read_text())
    assert isinstance(config["width"], int) and isinstance(config["height"], int)
    assert config["skeleton"][0] == {"loc": [264, 397], "name": "root", "parent": None}
    again = load_character(tmp_path / "copy")
    np.testing.assert_array_equal(again.texture, char1.texture)
    np.testing.assert_array_equal(again.mask, char1.mask)
    np.testing.assert_array_equal(again.skeleton.positions, char1.skeleton.positions)
    assert again.skeleton.names == char1.skeleton.names


@pytest.mark.parametrize("missing", ["texture.png", "mask.png", "char_cfg.yaml"])
def test_missing_file_is_named(sample_data_dir, tmp_path, missing):
    folder = tmp_path / "char"
    shutil.copytree(sample_data_dir / "characters" / "char1", folder)
    (folder / missing).chmod(0o644)
    (folder / missing).unlink()
    with pytest.raises(CharacterError, match=f"missing {missing}"):
        load_character(folder)


def test_mismatched_sizes_are_reported(sample_data_dir, tmp_path):
    folder = tmp_path / "char"
    shutil.copytree(sample_data_dir / "characters" / "char1", folder)
    for path in folder.iterdir():
        path.chmod(0o644)
    config = yaml.safe_load((folder / "char_cfg.yaml").read_text())
    config["width"] += 3
    (folder / "char_cfg.yaml").write_text(yaml.safe_dump(config))
    with pytest.raises(CharacterError, match=r"texture.png: image is 508x602 but char_cfg.yaml says width=511"):
        load_character(folder)


def test_empty_mask_is_a_clear_error(char1):
    with pytest.raises(CharacterError, match="no figure"):
        character_from_keypoints(char1.texture, np.zeros(char1.mask.shape, bool), figure_keypoints())


def test_rig_from_keypoints_follows_the_paper():
    keypoints = figure_keypoints()
    skeleton = skeleton_from_keypoints(keypoints)
    assert skeleton.names == JOINT_NAMES
    np.testing.assert_allclose(skeleton.position("root"), [100, 170])
    np.testing.assert_allclose(skeleton.position("torso"), [100, 80])
    np.testing.assert_allclose(skeleton.position("neck"), [100, 40])
    np.testing.assert_allclose(skeleton.position("left_hand"), [160, 160])
    np.testing.assert_allclose(skeleton.position("right_foot"), [72, 270])
    assert skeleton.names[int(skeleton.parents[skeleton.index("left_knee")])] == "left_hip"


def test_character_from_coco_ground_truth(tmp_path):
    keypoints = figure_keypoints()
    mask = figure_mask(keypoints)
    image = np.full((300, 200, 3), 255, np.uint8)
    image[mask] = (40, 40, 200)
    cv2.imwrite(str(tmp_path / "drawing.png"), image[..., ::-1])
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    polygon = max(contours, key=cv2.contourArea).reshape(-1).astype(float).tolist()
    ys, xs = np.nonzero(mask)
    bbox = [float(xs.min()), float(ys.min()), float(xs.max() - xs.min() + 1), float(ys.max() - ys.min() + 1)]
    coco = {
        "images": [{"id": 1, "file_name": "drawing.png", "width": 200, "height": 300}],
        "annotations": [{"id": 7, "image_id": 1, "category_id": 1, "bbox": bbox, "area": float(mask.sum()),
                         "iscrowd": 0, "segmentation": [polygon], "num_keypoints": 17,
                         "keypoints": keypoints.reshape(-1).astype(int).tolist()}],
        "categories": [{"id": 1, "name": "human figure", "keypoints": list(KEYPOINT_NAMES), "skeleton": []}],
    }
    dataset = CocoDataset.from_dict(json.loads(json.dumps(coco)))
    character = character_from_coco(dataset, 7, tmp_path)
    x0 = int(np.floor(bbox[0] - 0.05 * bbox[2]))
    np.testing.assert_allclose(character.skeleton.position("neck")[0], 100 - max(x0, 0))
    assert abs(int(character.mask.sum()) - int(mask.sum())) < 0.05 * mask.sum()
    save_character(character, tmp_path / "out")
    assert load_character(tmp_path / "out").skeleton.names == JOINT_NAMES


def test_mesh_conforms_to_the_mask_and_groups_triangles_by_bone(char1):
    mesh = build_mesh(char1.mask, char1.skeleton)
    assert 800 < mesh.num_vertices < 3000
    centroids = mesh.vertices[mesh.triangles].mean(axis=1)
    inside = char1.mask[np.round(centroids[:, 1]).astype(int), np.round(centroids[:, 0]).astype(int)]
    assert inside.mean() > 0.99
    edges = [mesh.vertices[mesh.triangles[:, k]] - mesh.vertices[mesh.triangles[:, 0]] for k in (1, 2)]
    area = np.abs(edges[0][:, 0] * edges[1][:, 1] - edges[0][:, 1] * edges[1][:, 0]).sum() / 2
    assert abs(area - char1.mask.sum()) < 0.05 * char1.mask.sum()
    # Every bone of nonzero length (all but root->hip, the reference's zero-length twin) owns triangles.
    names = char1.skeleton.names
    assert {names[g] for g in np.unique(mesh.groups)} == set(names) - {"root", "hip"}
    uv = mesh.texture_coordinates(char1.width, char1.height)
    assert uv.min() >= 0 and uv.max() <= 1
    # A left-foot triangle lies in the left lower leg group.
    foot = char1.skeleton.position("left_foot")
    nearest = np.argmin(np.linalg.norm(centroids - foot, axis=1))
    assert names[mesh.groups[nearest]] == "left_foot"  # the bone left_knee -> left_foot


def test_arap_rest_pose_stays_at_rest_and_rigid_motion_is_rigid(char1):
    mesh = build_mesh(char1.mask, char1.skeleton, target_vertices=400)
    handles = char1.skeleton.positions
    deformer = ArapDeformer(mesh.vertices, mesh.triangles, handles)
    np.testing.assert_allclose(deformer.deform(handles), mesh.vertices, atol=1e-6)
    angle = np.deg2rad(40)
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    center, shift = np.array([250.0, 300.0]), np.array([30.0, -12.0])
    moved = (handles - center) @ rotation.T + center + shift
    expected = (mesh.vertices - center) @ rotation.T + center + shift
    np.testing.assert_allclose(deformer.deform(moved), expected, atol=1e-5)
    # Many frames at once equal one by one, and the prefactorised solve equals solving from scratch.
    frames = np.stack([handles, moved, handles + 5.0])
    batch = deformer.deform(frames)
    np.testing.assert_allclose(batch[1], expected, atol=1e-5)
    bent = handles.copy()
    bent[char1.skeleton.index("left_hand")] += (40.0, -60.0)
    np.testing.assert_allclose(deformer.deform(bent), deformer.deform_resolving(bent), atol=1e-6)
    # A bent arm keeps the far-away leg where it was.
    leg = mesh.groups == char1.skeleton.index("right_foot")
    leg_vertices = np.unique(mesh.triangles[leg])
    assert np.abs(deformer.deform(bent)[leg_vertices] - mesh.vertices[leg_vertices]).max() < 2.0


def _covered_px(vertices, triangles):
    """Pixels (at 1/4 px) the union of ``triangles`` covers: a folded cloth covers less than it did at rest."""
    offset = vertices.min(axis=0) - 2
    size = np.ceil(np.ptp(vertices, axis=0) + 6).astype(int)
    image = np.zeros((size[1] * 4, size[0] * 4), np.uint8)
    for triangle in triangles:
        cv2.fillConvexPoly(image, np.round((vertices[triangle] - offset) * 16).astype(np.int32), 1, shift=2)
    return int(image.sum())


def test_a_skirt_turns_with_the_pelvis_instead_of_folding_between_wide_apart_legs(sample_data_dir):
    """char2's skirt fills the space between her thighs; in dab's wide squat (frames 240-300) the thighs pulled it
    into a pouch covering down to 82% of its drawn area. Following the pelvis, it keeps its area (102-105%); char1
    and char3 have no skirt (their crotches fill a third of the thigh rows) and are rigged as before."""
    from amateur_drawings.animate.animation import load_motion, rig_character
    from amateur_drawings.animate.mesh import skirt_triangles
    from amateur_drawings.animate.retarget import prepare_motion, retarget
    from amateur_drawings.animate.retarget_plan import plan_for_character

    for name in ("char1", "char3"):
        character = load_character(sample_data_dir / "characters" / name)
        mesh = build_mesh(character.mask, character.skeleton)
        assert len(skirt_triangles(mesh, character.mask, character.skeleton)) == 0, name
    character = load_character(sample_data_dir / "characters" / "char2")
    motion = load_motion("dab")
    plan = plan_for_character(motion.bvh, character.skeleton, None, motion.settings)
    frames = np.arange(240, 301, 10)
    posed = retarget(prepare_motion(motion.bvh, plan, motion.settings), character.skeleton, frame_indices=frames)
    covered = {}
    for skirt in (False, True):
        rigged = rig_character(character, skirt=skirt)
        followers = skirt_triangles(rigged.mesh, character.mask, character.skeleton)
        assert len(followers) > 0.1 * len(rigged.mesh.triangles)
        skirt_mesh = rigged.mesh.triangles[followers]
        rest = _covered_px(rigged.mesh.vertices, skirt_mesh)
        np.testing.assert_allclose(rigged.deform(character.skeleton.positions), rigged.mesh.vertices, atol=1e-6)
        covered[skirt] = [_covered_px(vertices, skirt_mesh) / rest for vertices in rigged.deform(posed.joint_positions)]
    assert min(covered[False]) < 0.9  # the pouch
    assert min(covered[True]) > 0.97 and max(covered[True]) < 1.3, covered[True]  # kept, stretched a little
