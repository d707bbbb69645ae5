"""The AnimatedDrawings reference's configs taken unchanged: readers and their errors, any skeleton (six arms, four
legs), body-part groups and depth-driver draw order, motion config settings, MVC scenes rendered to files."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from PIL import Image, ImageSequence

from amateur_drawings.animate.animation import load_motion, rig_character
from amateur_drawings.animate.bvh import load_bvh
from amateur_drawings.animate.character import load_character
from amateur_drawings.animate.errors import AnimationError, CharacterError
from amateur_drawings.animate.reference_configs import (
    REFERENCE_CONFIGS_DIR, STAND_INS, load_motion_config, load_mvc_config, load_reference_retarget,
    resolve_reference_path,
)
from amateur_drawings.animate.retarget import prepare_motion, retarget
from amateur_drawings.animate.retarget_plan import plan_for_motion
from amateur_drawings.cli.main import main
from amateur_drawings.errors import ConfigError

MOTION = REFERENCE_CONFIGS_DIR / "motion"
RETARGET = REFERENCE_CONFIGS_DIR / "retarget"
MVC = REFERENCE_CONFIGS_DIR / "mvc"
SIX_ARMS = STAND_INS["examples/characters/char5"]
FOUR_LEGS = STAND_INS["examples/characters/char6"]


def posed(character_dir, motion_cfg, retarget_cfg, frames=None, retarget_plan=None, rig_rules=None):
    character = load_character(character_dir)
    motion = load_motion(motion_cfg)
    plan = retarget_plan or plan_for_motion(motion.bvh, retarget_cfg, motion.settings)
    prepared = prepare_motion(motion.bvh, plan, motion.settings)
    return character, prepared, retarget(prepared, character.skeleton, frame_indices=frames, rig_rules=rig_rules)


# --- Readers -------------------------------------------------------------------------------------------------


def test_every_reference_config_reads_unchanged():
    motions = {p.stem: load_motion_config(p) for p in sorted(MOTION.glob("*.yaml"))}
    assert motions["jumping"].start_frame_idx == 150 and motions["jumping"].end_frame_idx == 654
    assert motions["jesse_dance"].up == "+y" and motions["jesse_dance"].end_frame_idx is None
    assert motions["dab"].forward_perp_joint_vectors[0] == ("LeftShoulder", "RightShoulder")
    retargets = {p.stem: load_reference_retarget(p) for p in sorted(RETARGET.glob("*.yaml"))}
    assert len(retargets) == 8
    # The !!python/tuple tags become joint pairs.
    assert retargets["six_arms"].char_joint_bvh_joints_mapping["left_elbow2"] == ("LeftArm", "LeftForeArm")
    assert retargets["four_legs"].char_runtime_checks == []
    scenes = {p.stem: load_mvc_config(p) for p in sorted(MVC.glob("*.yaml"))}
    assert len(scenes) == 9
    # The reference's mvc_base_cfg.yaml defaults sit under each scene.
    assert scenes["export_gif_example"].view.WINDOW_DIMENSIONS == (500, 500)
    assert scenes["export_gif_example"].view.CAMERA_POS == (0.0, 0.7, 2.0)
    assert scenes["background_example"].view.WINDOW_DIMENSIONS == (300, 400)
    assert scenes["export_mp4_example"].output_path() == "./video.mp4"
    assert scenes["rokoko_motion_example"].output_path() is None  # interactive: no video


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("char_bodypart_groups:", "char_bodypart_group:"),
     r"four_legs\.yaml: char_bodypart_group: unknown key \(did you mean 'char_bodypart_groups'\?\)"),
    (lambda t: t.replace("method: pca", "method: pcaa", 1),
     r"four_legs\.yaml: bvh_projection_bodypart_groups\[0\]\.method"),
    (lambda t: t.replace("bvh_projection_bodypart_group_for_offset: Lower Limbs",
                         "bvh_projection_bodypart_group_for_offset: Legs"),
     r"four_legs\.yaml: char_bvh_root_offset\.bvh_projection_bodypart_group_for_offset: 'Legs' is not"),
    (lambda t: t.replace("  - LeftLeg\n  - LeftFoot\n  left_knee_b", "  - LeftLeg\n  left_knee_b", 1),
     r"four_legs\.yaml: char_joint_bvh_joints_mapping\.left_foot_b"),
    (lambda t: t.replace("left_foot_b: !!python/tuple", "left_foot_b: !!python/object/apply:os.getcwd", 1),
     r"four_legs\.yaml: line \d+, column \d+: YAML syntax error: could not determine a constructor"),
])
def test_retarget_config_errors_name_the_file_and_key(tmp_path, edit, message):
    path = tmp_path / "four_legs.yaml"
    path.write_text(edit((RETARGET / "four_legs.yaml").read_text()))
    with pytest.raises(ConfigError, match=message):
        load_reference_retarget(path)


def test_motion_and_scene_config_errors_name_the_file_and_key(tmp_path):
    motion = yaml.safe_load((MOTION / "dab.yaml").read_text())
    for change, message in (({"up": "+w"}, r"dab\.yaml: up"), ({"scale": 0}, r"dab\.yaml: scale"),
                            ({"start_frame_idx": -1}, r"dab\.yaml: start_frame_idx")):
        (tmp_path / "dab.yaml").write_text(yaml.safe_dump({**motion, **change}))
        with pytest.raises(ConfigError, match=message):
            load_motion_config(tmp_path / "dab.yaml")
    (tmp_path / "dab.yaml").write_text(yaml.safe_dump({k: v for k, v in motion.items() if k != "filepath"}))
    with pytest.raises(ConfigError, match=r"dab\.yaml: filepath"):
        load_motion_config(tmp_path / "dab.yaml")
    (tmp_path / "scene.yaml").write_text("scene:\n  ANIMATED_CHARACTERS:\n  - character_cfg: a.yaml\n    motion: b\n")
    with pytest.raises(ConfigError, match=r"scene\.yaml: scene\.ANIMATED_CHARACTERS\[0\]"):
        load_mvc_config(tmp_path / "scene.yaml")


def test_relative_paths_resolve_as_the_reference_resolves_them(tmp_path, monkeypatch, caplog):
    # From the reference's root: examples/... map onto the shipped sample data.
    found = resolve_reference_path("examples/characters/char1/char_cfg.yaml", "s.yaml", "character_cfg")
    assert found.parent.name == "char1" and found.is_file()
    assert resolve_reference_path("examples/config/motion/dab.yaml", "s.yaml", "motion_cfg") == MOTION / "dab.yaml"
    # A stand-in only when asked, with a warning naming both files; otherwise an error naming the file and the flag.
    with pytest.raises(ConfigError, match=r"s\.yaml: character_cfg: 'examples/characters/char5/char_cfg\.yaml' not "
                                          r"found \(looked in .*\); the project has a stand-in .*--stand-ins"):
        resolve_reference_path("examples/characters/char5/char_cfg.yaml", "s.yaml", "character_cfg")
    with caplog.at_level("WARNING"):
        stand_in = resolve_reference_path("examples/characters/char5/char_cfg.yaml", "s.yaml", "character_cfg",
                                          stand_ins=True)
    assert stand_in == SIX_ARMS / "char_cfg.yaml" and "char5" in caplog.text and "six_arms" in caplog.text
    # The current directory comes first.
    monkeypatch.chdir(tmp_path)
    (tmp_path / "examples" / "config" / "motion").mkdir(parents=True)
    (tmp_path / "examples" / "config" / "motion" / "dab.yaml").write_text("x: 1\n")
    assert resolve_reference_path("examples/config/motion/dab.yaml", "s.yaml", "m").resolve() == (
        tmp_path / "examples" / "config" / "motion" / "dab.yaml").resolve()
    with pytest.raises(ConfigError, match=r"s\.yaml: scene\.ANIMATED_CHARACTERS\[0\]\.character_cfg: "
                                          r"'examples/characters/char4/char_cfg.yaml' not found"):
        resolve_reference_path("examples/characters/char4/char_cfg.yaml", "s.yaml",
                               "scene.ANIMATED_CHARACTERS[0].character_cfg")


# --- Motion config settings ----------------------------------------------------------------------------------


def test_motion_config_frame_range_scale_and_up(tmp_path):
    jumping = load_motion(MOTION / "jumping.yaml")
    plan = plan_for_motion(jumping.bvh, RETARGET / "fair1_ppf.yaml", jumping.settings)
    prepared = prepare_motion(jumping.bvh, plan, jumping.settings)
    assert len(prepared.positions) == 654 - 150  # the 150 idle frames skipped
    whole = prepare_motion(jumping.bvh, plan)
    np.testing.assert_allclose(prepared.positions[0], whole.positions[150] * 0.025, atol=1e-9)  # scale applied
    assert prepared.up == "+z"
    # An explicit up overrides detection: +y on this Z-up clip lays the actor on its side (head not above hips).
    config = yaml.safe_load((MOTION / "zombie.yaml").read_text())
    config.update(up="+y", filepath=str(load_motion(MOTION / "zombie.yaml").bvh.source), end_frame_idx=5000)
    (tmp_path / "zombie_y.yaml").write_text(yaml.safe_dump(config))
    sideways = load_motion(tmp_path / "zombie_y.yaml")
    prepared = prepare_motion(sideways.bvh, plan_for_motion(sideways.bvh, RETARGET / "fair1_ppf.yaml",
                                                            sideways.settings), sideways.settings)
    assert prepared.up == "+y" and len(prepared.positions) == sideways.bvh.num_frames  # end clamped to the clip
    assert prepared.frame_time_s == sideways.bvh.frame_time_s
    (tmp_path / "slow.yaml").write_text(yaml.safe_dump({**config, "frame_time": 0.1}))
    slow = load_motion(tmp_path / "slow.yaml")
    assert prepare_motion(slow.bvh, plan, slow.settings).frame_time_s == 0.1  # frame_time overrides the BVH's
    head = prepared.positions[:, sideways.bvh.joint_index("Head"), 1]
    assert np.median(head) < 0.5 * np.abs(prepared.positions[:, sideways.bvh.joint_index("Head")]).max()
    for key, value, message in (("groundplane_joint", "LeftToe", r"groundplane_joint: .*zombie\.bvh has no joint Left"),
                                ("forward_perp_joint_vectors", [["LeftShoulder", "RightCollar"]],
                                 r"forward_perp_joint_vectors: .*zombie\.bvh has no joint RightCollar")):
        (tmp_path / "named.yaml").write_text(yaml.safe_dump({**config, key: value}))
        named = load_motion(tmp_path / "named.yaml")
        with pytest.raises(AnimationError, match=r"named\.yaml: " + message):
            prepare_motion(named.bvh, plan, named.settings)
    config.update(start_frame_idx=800, end_frame_idx=700)
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(config))
    bad = load_motion(tmp_path / "bad.yaml")
    with pytest.raises(AnimationError, match=r"bad\.yaml: start_frame_idx 800 must be below end_frame_idx 700"):
        prepare_motion(bad.bvh, plan_for_motion(bad.bvh, RETARGET / "fair1_ppf.yaml", bad.settings), bad.settings)


# --- Any skeleton --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("rig_rules", ["drawn", "reference"])
def test_six_arms_all_follow_the_clips_arms_and_keep_their_fan(rig_rules):
    character, prepared, result = posed(SIX_ARMS, MOTION / "dab.yaml", RETARGET / "six_arms.yaml",
                                        frames=np.arange(0, 339, 10), rig_rules=rig_rules)
    skeleton = character.skeleton
    assert len(skeleton.names) == 28  # root, hip, torso, neck, 3 x 2 arms of 3 joints, 2 legs of 3
    for parent, child in skeleton.bones():  # every bone keeps its drawn length
        rest = np.linalg.norm(skeleton.positions[child] - skeleton.positions[parent])
        lengths = np.linalg.norm(result.joint_positions[:, child] - result.joint_positions[:, parent], axis=1)
        np.testing.assert_allclose(lengths, rest, atol=1e-6, err_msg=skeleton.names[child])

    def angles(name):
        child = skeleton.index(name)
        vector = result.joint_positions[:, child] - result.joint_positions[:, int(skeleton.parents[child])]
        return np.unwrap(np.arctan2(vector[:, 1], vector[:, 0]))

    for side in ("left", "right"):
        turns = [angles(f"{side}_elbow{k}") for k in (1, 2, 3)]
        for turn in turns:
            assert np.ptp(turn) > 1.0  # each upper arm swings with the dab (radians)
        # All three swing together (one BVH arm drives them): fanned as drawn, constant distinct offsets; by the
        # reference's rules, on top of one another.
        for k in (1, 2):
            offset = turns[k] - turns[0]
            assert np.ptp(offset) < 1e-6
            assert abs(offset[0]) > 0.3 if rig_rules == "drawn" else abs(offset[0]) < 1e-6
    # Each arm is one draw pass, ordered by the depth of its hand each frame: every bone is drawn every frame.
    assert result.draw_order.shape[1] == len(skeleton.names) - 1
    assert all(sorted(row) == sorted(range(1, len(skeleton.names))) for row in result.draw_order)


def test_four_legs_front_and_back_legs_walk(tmp_path):
    character, prepared, result = posed(FOUR_LEGS, MOTION / "zombie.yaml", RETARGET / "four_legs.yaml",
                                        frames=np.arange(0, 779, 10))
    index = character.skeleton.index
    for end in ("f", "b"):
        foot = result.joint_positions[:, index(f"left_foot_{end}")] - result.joint_positions[:, index("root")]
        assert np.ptp(foot[:, 0]) > 10  # the foot swings under the body
    # Front and back legs are driven by the same BVH leg: they move alike.
    front = result.joint_positions[:, index("left_foot_f")] - result.joint_positions[:, index("left_hip_f")]
    back = result.joint_positions[:, index("left_foot_b")] - result.joint_positions[:, index("left_hip_b")]
    np.testing.assert_allclose(front, back, atol=2.0)
    # A quadruped whose front legs follow the clip's arms: a retarget config mapping them so.
    text = (RETARGET / "four_legs.yaml").read_text()
    text = text.replace("left_foot_f: !!python/tuple\n  - LeftLeg\n  - LeftFoot",
                        "left_foot_f: !!python/tuple\n  - LeftForeArm\n  - LeftHand")
    text = text.replace("left_knee_f: !!python/tuple\n  - LeftUpLeg\n  - LeftLeg",
                        "left_knee_f: !!python/tuple\n  - LeftArm\n  - LeftForeArm")
    (tmp_path / "arms_front.yaml").write_text(text)
    _, prepared, by_arms = posed(FOUR_LEGS, MOTION / "zombie.yaml", tmp_path / "arms_front.yaml",
                                 frames=np.arange(0, 779, 10))
    arm = prepared.positions[np.arange(0, 779, 10)]
    upper = arm[:, prepared.motion.joint_index("LeftForeArm")] - arm[:, prepared.motion.joint_index("LeftArm")]
    knee = by_arms.joint_positions[:, index("left_knee_f")] - by_arms.joint_positions[:, index("left_hip_f")]
    plane = by_arms.planes["Upper Limbs"]
    expected = upper[:, [2, 1]] * (-1, -1) if plane == "frontal" else upper[:, [0, 1]] * (1, -1)
    cosine = (knee * expected).sum(axis=1) / np.linalg.norm(knee, axis=1) / np.linalg.norm(expected, axis=1)
    assert cosine.min() > 0.999  # the front thigh points where the BVH upper arm points on screen


def test_a_retarget_config_naming_joints_the_character_lacks_is_refused(sample_data_dir):
    with pytest.raises(AnimationError, match=r"six_arms\.yaml: names character joints the skeleton lacks: "
                                             r"left_elbow1"):
        posed(sample_data_dir / "characters" / "char1", MOTION / "dab.yaml", RETARGET / "six_arms.yaml", frames=[0])


def test_draw_order_follows_the_depth_drivers_for_human_characters_too(sample_data_dir):
    # zombie with our own config: the arm whose hand is behind the body plane is drawn before the trunk.
    character = load_character(sample_data_dir / "characters" / "char1")
    bvh = load_bvh(load_motion("zombie").bvh.source)
    plan = plan_for_motion(bvh)
    prepared = prepare_motion(bvh, plan)
    result = retarget(prepared, character.skeleton)
    names = character.skeleton.names
    hand = prepared.positions[:, bvh.joint_index("LeftHand")]
    depth = hand[:, 0] if result.planes["arms"] == "frontal" else hand[:, 2]  # facing right
    position = {f: list(row) for f, row in enumerate(result.draw_order)}
    for f in range(0, len(hand), 7):
        before_trunk = position[f].index(names.index("left_hand")) < position[f].index(names.index("torso"))
        assert before_trunk == (depth[f] < 0), f


def test_runtime_check_unmaps_a_neck_drawn_below_the_shoulders(sample_data_dir):
    character = load_character(sample_data_dir / "characters" / "char1")
    positions = character.skeleton.positions.copy()
    index = character.skeleton.index
    positions[index("neck")] = positions[index("torso")] + (0, 60)  # a tadpole: the head below the shoulders
    tadpole = character.skeleton.with_positions(positions)
    motion = load_motion(MOTION / "dab.yaml")
    prepared = prepare_motion(motion.bvh, plan_for_motion(motion.bvh, RETARGET / "fair1_ppf.yaml", motion.settings),
                              motion.settings)
    assert retarget(prepared, tadpole, frame_indices=[0, 100]).unmapped == ("neck",)
    assert retarget(prepared, character.skeleton, frame_indices=[0]).unmapped == ()


# --- Scenes and the CLI --------------------------------------------------------------------------------------


def gif_frames(path):
    return [np.array(frame.convert("RGBA")) for frame in ImageSequence.Iterator(Image.open(path))]


@pytest.mark.parametrize("scene", ["export_gif_example", "multiple_characters_example", "six_arms_example",
                                   "four_legs_example", "different_bvh_skeleton_example", "rokoko_motion_example"])
def test_reference_scenes_render_upright_and_moving(scene, tmp_path, capsys):
    out = tmp_path / f"{scene}.gif"
    # char5, char6 and jesse_dance.bvh are not shipped: their scenes need the stand-ins asked for.
    stand_ins = ["--stand-ins"] if scene in ("six_arms_example", "four_legs_example", "rokoko_motion_example") else []
    assert main(["animate", "--scene", str(MVC / f"{scene}.yaml"), "--out", str(out), "--max-frames", "40",
                 "--json", *stand_ins]) == 0
    summary = yaml.safe_load(capsys.readouterr().out)
    assert summary["size_wh"] == [500, 500] and summary["frames"] == 40
    frames = gif_frames(out)
    alpha = np.stack([f[..., 3] > 0 for f in frames])
    assert alpha.any(axis=(1, 2)).all()
    # Upright: the figure is taller than wide in the first frame, and it moves.
    ys, xs = np.nonzero(alpha[0])
    assert np.ptp(ys) > 0.8 * np.ptp(xs) / (2 if scene == "multiple_characters_example" else 1)
    assert (alpha[0] != alpha[-1]).mean() > 0.002
    if scene == "multiple_characters_example":  # two characters side by side, as placed by their configs
        columns = alpha[0].any(axis=0)
        assert columns[:200].any() and columns[300:].any()


def test_scene_output_path_mp4_and_interactive_scenes(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["animate", "--scene", str(MVC / "export_mp4_example.yaml"), "--max-frames", "6"]) == 0
    assert (tmp_path / "video.mp4").stat().st_size > 0  # the scene's own ./video.mp4, from the current directory
    assert main(["animate", "--scene", str(MVC / "interactive_window_example.yaml")]) != 0
    err = capsys.readouterr().err
    assert "interactive_window_example.yaml: the scene has no output video" in err and "give --out" in err
    assert main(["animate", "--scene", str(MVC / "background_example.yaml"), "--out", "b.gif"]) != 0
    err = capsys.readouterr().err
    assert "background_example.yaml: scene.ANIMATED_CHARACTERS[0].character_cfg" in err and "char4" in err


def test_scene_with_background_image(tmp_path, sample_data_dir):
    background = np.zeros((40, 30, 3), np.uint8)
    background[..., 1] = 200
    Image.fromarray(background).save(tmp_path / "green.png")
    scene = yaml.safe_load((MVC / "background_example.yaml").read_text())
    scene["view"]["BACKGROUND_IMAGE"] = str(tmp_path / "green.png")
    scene["scene"]["ANIMATED_CHARACTERS"][0]["character_cfg"] = "examples/characters/char2/char_cfg.yaml"
    (tmp_path / "bg.yaml").write_text(yaml.safe_dump(scene))
    assert main(["animate", "--scene", str(tmp_path / "bg.yaml"), "--out", str(tmp_path / "bg.gif"),
                 "--max-frames", "3"]) == 0
    frame = gif_frames(tmp_path / "bg.gif")[0]
    assert frame.shape[:2] == (400, 300)  # WINDOW_DIMENSIONS [300, 400] is width, height
    assert (frame[..., 3] == 255).all()  # the background fills the window
    corner = frame[:20, :20, :3].reshape(-1, 3).mean(axis=0)
    assert corner[1] > 150 and corner[0] < 40 and corner[2] < 40
    assert (np.abs(frame[..., :3].astype(int) - (0, 200, 0)).sum(axis=2) > 60).mean() > 0.01  # the figure over it


def test_animate_takes_reference_motion_and_retarget_configs(tmp_path, capsys):
    out = tmp_path / "jumping.gif"
    assert main(["animate", "--character", "char3", "--motion", str(MOTION / "jumping.yaml"), "--retarget",
                 str(RETARGET / "fair1_ppf.yaml"), "--out", str(out), "--max-frames", "5", "--json"]) == 0
    summary = yaml.safe_load(capsys.readouterr().out)
    assert set(summary["planes"]) == {"Upper Limbs", "Lower Limbs", "Trunk"} and out.stat().st_size > 0
    rigged = rig_character(load_character(STAND_INS["examples/characters/char6"]))
    assert rigged.mesh.num_vertices > 100  # a non-human skeleton meshes and rigs


# --- Side by side with the reference's own retargeter --------------------------------------------------------


def _reference_fixture():
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "data" / "reference_retarget" / "reference_retarget.json"
    return json.loads(path.read_text())


@pytest.mark.parametrize("pair", sorted(_reference_fixture()["pairs"]))
def test_planes_angles_and_depths_match_the_references_retargeter(pair):
    """tests/data/reference_retarget/reference_retarget.json holds what the reference's Retargeter computed for its
    example pairs (make_reference_fixture.py beside it): every group's plane, every 10th frame's bone orientations,
    depth-driver depths and root offsets. Ours agree to float32 rounding."""
    from amateur_drawings.animate.retarget import choose_planes, reference_orientations_deg, view_depth

    fixture = _reference_fixture()
    expected, every = fixture["pairs"][pair], fixture["every_nth_frame"]
    motion_name, retarget_name = pair.split("+")
    motion = load_motion(MOTION / f"{motion_name}.yaml", stand_ins=True)  # jesse_dance: the fixture's clip too
    plan = plan_for_motion(motion.bvh, RETARGET / f"{retarget_name}.yaml", motion.settings)
    prepared = prepare_motion(motion.bvh, plan, motion.settings)
    planes = choose_planes(prepared)
    assert planes == expected["planes"]
    assert len(prepared.positions) == expected["frames"]
    ours = reference_orientations_deg(prepared, planes)
    assert set(ours) == set(expected["orientations_deg"])
    for joint, angles in expected["orientations_deg"].items():
        difference = (ours[joint][::every] - np.asarray(angles) + 180.0) % 360.0 - 180.0
        assert np.abs(difference).max() < 0.01, joint
    for joint, depths in expected["depths"].items():
        plane = planes[plan.plane_group_of_joint(joint, "depth")]
        mine = view_depth(prepared.positions[::every, motion.bvh.joint_index(joint)], plane, 1.0)
        np.testing.assert_allclose(mine, depths, atol=1e-4, err_msg=joint)
    # Root motion (at a scale of 1, y up): the same on a sagittal plane. On a frontal one the reference moves the root
    # along (-f_z, -f_x) for the forward vector f (in the clip turned so that its first frame faces +X), which is
    # lateral only while f stays along X; ours along the true lateral axis: recomputed with its formula, they agree.
    from amateur_drawings.animate.retarget import project

    reference = np.asarray(expected["root_offsets"])
    ours = project(prepared.root_path - prepared.root_path[:1], planes[plan.root_group], 1.0) * (1, -1)
    if planes[plan.root_group] == "frontal":
        ours[:, 0] = np.cumsum(_reference_lateral_steps(prepared, motion.settings.scale))
    np.testing.assert_allclose(ours[::every], reference, atol=1e-3)


def _reference_lateral_steps(prepared, scale):
    """Per frame, the reference's frontal root step: (-f_z, -f_x) . (dx, dz), in the clip turned about +Y so that
    its first frame's forward vector f is +X."""
    from amateur_drawings.animate.bvh import up_axis_rotation

    plan, bvh = prepared.config, prepared.motion  # the clip already sliced to the motion config's frames
    world = bvh.world_positions() * scale @ up_axis_rotation(prepared.up).T
    index = bvh.joint_index
    across = sum((world[:, index(b)] - world[:, index(a)])
                 / np.linalg.norm(world[:, index(b)] - world[:, index(a)], axis=1, keepdims=True)
                 for a, b in plan.forward_pairs)
    forward = np.stack([across[:, 2], np.zeros(len(across)), -across[:, 0]], axis=1)
    forward /= np.linalg.norm(forward, axis=1, keepdims=True)
    cos, sin = forward[0, 0], forward[0, 2]

    def turn(points):
        return np.stack([cos * points[..., 0] + sin * points[..., 2], points[..., 1],
                         -sin * points[..., 0] + cos * points[..., 2]], axis=-1)

    forward, root = turn(forward), turn(world[:, 0])
    step = np.diff(root, axis=0, prepend=root[:1])
    return -forward[:, 2] * step[:, 0] - forward[:, 0] * step[:, 2]


def test_character_configs_list_joints_in_any_order_and_name_bad_parents(sample_data_dir, tmp_path):
    import shutil

    folder = tmp_path / "char"
    shutil.copytree(sample_data_dir / "characters" / "char1", folder)
    config = yaml.safe_load((folder / "char_cfg.yaml").read_text())
    config["skeleton"] = config["skeleton"][::-1]  # children before parents: the reference accepts it
    (folder / "char_cfg.yaml").write_text(yaml.safe_dump(config))
    reordered = load_character(folder).skeleton
    original = load_character(sample_data_dir / "characters" / "char1").skeleton
    assert set(reordered.names) == set(original.names)
    for name in original.names:
        np.testing.assert_array_equal(reordered.position(name), original.position(name))
        parent = original.parents[original.index(name)]
        got = reordered.parents[reordered.index(name)]
        assert (parent < 0 and got < 0) or original.names[parent] == reordered.names[got]
    config["skeleton"][0]["parent"] = "tail"
    (folder / "char_cfg.yaml").write_text(yaml.safe_dump(config))
    with pytest.raises(CharacterError, match=r"char_cfg\.yaml: skeleton\[0\] \(left_foot\): parent 'tail' is not"):
        load_character(folder)


def test_configs_named_as_in_the_references_tree(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no examples/ here: the shipped copies answer
    assert main(["animate", "--scene", "examples/config/mvc/six_arms_example.yaml", "--out", "six.gif",
                 "--max-frames", "2", "--stand-ins"]) == 0
    assert main(["animate", "--character", "char1", "--motion", "examples/config/motion/jumping.yaml", "--retarget",
                 "examples/config/retarget/fair1_ppf.yaml", "--out", "j.gif", "--max-frames", "2"]) == 0
    assert (tmp_path / "six.gif").stat().st_size > 0 and (tmp_path / "j.gif").stat().st_size > 0


def test_a_scene_inside_a_reference_checkout_finds_the_files_beside_it_from_anywhere(tmp_path, monkeypatch,
                                                                                   capsys, caplog):
    """Run from outside the reference's root, a scene's relative paths resolve from that root (found from the scene
    file's location) before the shipped copies, and the stand-ins are never taken silently."""
    import shutil

    checkout = tmp_path / "AnimatedDrawings"
    shutil.copytree(REFERENCE_CONFIGS_DIR / "mvc", checkout / "examples" / "config" / "mvc")
    shutil.copytree(REFERENCE_CONFIGS_DIR / "motion", checkout / "examples" / "config" / "motion")
    shutil.copytree(REFERENCE_CONFIGS_DIR / "retarget", checkout / "examples" / "config" / "retarget")
    # The checkout's own six-armed character: here a copy of the stand-in with its neck moved by 3 px, so the test
    # sees which of the two was loaded.
    shutil.copytree(SIX_ARMS, checkout / "examples" / "characters" / "char5")
    config_path = checkout / "examples" / "characters" / "char5" / "char_cfg.yaml"
    config = yaml.safe_load(config_path.read_text())
    neck = next(joint for joint in config["skeleton"] if joint["name"] == "neck")
    neck["loc"][0] += 3
    config_path.write_text(yaml.safe_dump(config))
    (checkout / "examples" / "bvh" / "fair1").mkdir(parents=True)
    (checkout / "examples" / "bvh" / "fair1" / "dab.bvh").write_text("not a BVH")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    from amateur_drawings.animate.scene import load_scene

    # The checkout's (broken) dab.bvh is the one read, not the shipped copy: the error names it.
    scene_file = checkout / "examples" / "config" / "mvc" / "six_arms_example.yaml"
    assert main(["animate", "--scene", str(scene_file), "--out", "six.gif", "--max-frames", "2"]) != 0
    assert str(checkout / "examples" / "bvh" / "fair1" / "dab.bvh") in capsys.readouterr().err
    shutil.copy(MOTION.parent.parent / "motions" / "fair1" / "dab.bvh", checkout / "examples" / "bvh" / "fair1")
    with caplog.at_level("WARNING"):
        scene = load_scene(scene_file)
    assert "stand-in" not in caplog.text
    character = scene.characters[0]
    assert character.character_cfg == config_path
    assert character.rigged.character.skeleton.position("neck")[0] == neck["loc"][0]
    assert character.motion_cfg == checkout / "examples" / "config" / "motion" / "dab.yaml"
    # What the checkout lacks is an error naming the scene, the key and the file, with where it looked.
    shutil.rmtree(checkout / "examples" / "characters" / "char5")
    assert main(["animate", "--scene", str(scene_file), "--out", "six.gif", "--max-frames", "2"]) != 0
    err = capsys.readouterr().err
    assert ("six_arms_example.yaml: scene.ANIMATED_CHARACTERS[0].character_cfg: "
            "'examples/characters/char5/char_cfg.yaml' not found") in err and "--stand-ins" in err


def test_our_own_retarget_format_drives_a_six_armed_character(tmp_path):
    # Our format with the reference's draw passes, plane classes and root chains for the extra arms.
    from amateur_drawings.animate.retarget_plan import CONFIG_DIR

    config = yaml.safe_load((CONFIG_DIR / "fair1.yaml").read_text())
    for side, bvh_side in (("left", "Left"), ("right", "Right")):
        for name in ("elbow", "hand", "shoulder"):
            config["bones"].pop(f"{side}_{name}")
        for k in (1, 2, 3):
            config["bones"][f"{side}_elbow{k}"] = [f"{bvh_side}Arm", f"{bvh_side}ForeArm"]
            config["bones"][f"{side}_hand{k}"] = [f"{bvh_side}ForeArm", f"{bvh_side}Hand"]
    config["bone_planes"] = {name: "arms" for name in config["bones"] if "elbow" in name or "hand" in name}
    trunk = ["hip", "torso", "neck", "right_hip", "left_hip"] + [f"{s}_shoulder{k}" for s in ("left", "right")
                                                               for k in (1, 2, 3)]
    config["char_bodypart_groups"] = [{"bvh_depth_drivers": ["Hips"], "char_joints": trunk}] + [
        {"bvh_depth_drivers": [f"{bvh}Hand"], "char_joints": [f"{side}_elbow{k}", f"{side}_hand{k}"]}
        for side, bvh in (("left", "Left"), ("right", "Right")) for k in (1, 2, 3)] + [
        {"bvh_depth_drivers": [f"{bvh}Foot"], "char_joints": [f"{side}_knee", f"{side}_foot"]}
        for side, bvh in (("left", "Left"), ("right", "Right"))]
    (tmp_path / "six.yaml").write_text(yaml.safe_dump(config))
    character, prepared, result = posed(SIX_ARMS, "dab", tmp_path / "six.yaml", frames=np.arange(0, 339, 20))
    assert result.planes["arms"] in ("frontal", "sagittal") and result.draw_order.shape[1] == 27
    index = character.skeleton.index
    for k in (1, 2, 3):
        hand = result.joint_positions[:, index(f"right_hand{k}")]
        assert np.ptp(hand[:, 1]) > 50  # every right arm swings with the dab
    # Without them, the human default passes name joints this character lacks, and the error names the file.
    with pytest.raises(AnimationError, match=r"six\.yaml: names character joints the skeleton lacks: left_should"):
        config.pop("char_bodypart_groups")
        (tmp_path / "six.yaml").write_text(yaml.safe_dump(config))
        posed(SIX_ARMS, "dab", tmp_path / "six.yaml", frames=[0])


def test_scene_view_options_draw_the_rig_without_the_texture(tmp_path):
    scene = yaml.safe_load((MVC / "export_gif_example.yaml").read_text())
    scene["view"] = {"DRAW_AD_RIG": True, "DRAW_AD_TXTR": False}
    (tmp_path / "rig.yaml").write_text(yaml.safe_dump(scene))
    assert main(["animate", "--scene", str(tmp_path / "rig.yaml"), "--out", str(tmp_path / "rig.gif"),
                 "--max-frames", "2"]) == 0
    frame = gif_frames(tmp_path / "rig.gif")[0]
    drawn = frame[..., 3] > 0
    red = drawn & (frame[..., 0] > 150) & (frame[..., 1] < 110) & (frame[..., 2] < 110)
    assert red.sum() > 300 and red.sum() > 0.8 * drawn.sum()  # bones and joints only, no drawing


# --- Side by side with the reference's own poses (rig_rules: reference) --------------------------------------


def _reference_poses():
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "data" / "reference_poses" / "reference_poses.json"
    return json.loads(path.read_text())


def _scene_joint_errors_px(scene: dict, name: str, rig_rules: str | None) -> list[np.ndarray]:
    """Per character of a fixture scene: ``(frames, joints)`` distances in window pixels between the reference's
    joints and ours, posed by ``rig_rules`` and placed in the window the way our scenes place them."""
    from pathlib import Path

    from amateur_drawings.animate.animation import Motion
    from amateur_drawings.animate.character import skeleton_from_config
    from amateur_drawings.animate.retarget_plan import MotionSettings
    from amateur_drawings.animate.scene import character_to_window
    from amateur_drawings.sample_data import MOTIONS_DIR

    view = load_mvc_config(MVC / f"{name}.yaml").view
    errors = []
    for entry in scene["characters"]:
        skeleton = skeleton_from_config(entry["char_cfg"]["skeleton"], entry["character_cfg"])
        motion_cfg = REFERENCE_CONFIGS_DIR / Path(entry["motion_cfg"]).relative_to("examples/config")
        config = load_motion_config(motion_cfg)
        clip = MOTIONS_DIR / Path(config.filepath).relative_to("examples/bvh")
        if not clip.exists():  # jesse_dance: the fixture ran the reference on the shipped stand-in clip too
            clip = STAND_INS["examples/bvh/rokoko/jesse_dance.bvh"]
        motion = Motion(load_bvh(clip), MotionSettings.from_config(config, str(motion_cfg)))
        plan = plan_for_motion(motion.bvh, REFERENCE_CONFIGS_DIR / Path(entry["retarget_cfg"]).relative_to(
            "examples/config"), motion.settings)
        prepared = prepare_motion(motion.bvh, plan, motion.settings)
        result = retarget(prepared, skeleton, frame_indices=np.asarray(entry["bvh_frames"]), rig_rules=rig_rules)
        root = skeleton.positions[int(np.flatnonzero(skeleton.parents < 0)[0])]
        unit = max(entry["char_cfg"]["width"], entry["char_cfg"]["height"])
        pixels, _ = character_to_window(result.joint_positions, root, unit, plan.start_location, view)
        order = [skeleton.index(joint) for joint in entry["joint_names"]]
        errors.append(np.linalg.norm(pixels[:, order] - np.asarray(entry["joints_px"]), axis=-1))
    return errors


@pytest.mark.parametrize("name", sorted(_reference_poses()["scenes"]))
def test_reference_rig_rules_reproduce_the_references_joints(name):
    """tests/data/reference_poses/reference_poses.json: the joints the reference's own code draws in its seven
    example scenes that render to a file, every 10th frame, in window pixels (make_reference_poses.py beside it).
    The reference's retarget configs default to rig_rules "reference": mean <= 0.5 px and max <= 2 px (the
    issue's bar; measured: under 0.01 px, the fixture's rounding). Our own rules differ by design."""
    scene = _reference_poses()["scenes"][name]
    for errors in _scene_joint_errors_px(scene, name, None):
        assert errors.mean() <= 0.5 and errors.max() <= 2.0, (errors.mean(), errors.max())
        assert errors.max() < 0.02
    drawn = np.concatenate([e.ravel() for e in _scene_joint_errors_px(scene, name, "drawn")])
    assert drawn.max() > 2.0  # the side by side is not vacuous: the project's rules move the joints


def test_scenes_default_to_the_reference_rules_and_take_the_key_and_flag(tmp_path, capsys):
    scene = MVC / "export_gif_example.yaml"
    assert main(["animate", "--scene", str(scene), "--out", str(tmp_path / "a.gif"), "--max-frames", "2",
                 "--json"]) == 0
    assert yaml.safe_load(capsys.readouterr().out)["rig_rules"] == "reference"
    tree = yaml.safe_load(scene.read_text())
    tree["rig_rules"] = "drawn"
    (tmp_path / "drawn.yaml").write_text(yaml.safe_dump(tree))
    for flag, expected in (([], "drawn"), (["--rig-rules", "reference"], "reference")):
        assert main(["animate", "--scene", str(tmp_path / "drawn.yaml"), "--out", str(tmp_path / "b.gif"),
                     "--max-frames", "2", "--json", *flag]) == 0
        assert yaml.safe_load(capsys.readouterr().out)["rig_rules"] == expected
    # A character with our own retarget format gets our rules; the reference's retarget config, the reference's.
    for retarget_args, expected in (([], "drawn"), (["--retarget", str(RETARGET / "fair1_ppf.yaml")], "reference"),
                                    (["--rig-rules", "reference"], "reference")):
        assert main(["animate", "--character", "char2", "--motion", "dab", "--out", str(tmp_path / "c.gif"),
                     "--max-frames", "2", "--json", *retarget_args]) == 0
        assert yaml.safe_load(capsys.readouterr().out)["rig_rules"] == expected
    # Our own retarget format takes the key too.
    from amateur_drawings.animate.retarget_plan import CONFIG_DIR

    ours = yaml.safe_load((CONFIG_DIR / "fair1.yaml").read_text())
    ours["rig_rules"] = "reference"
    (tmp_path / "fair1_reference.yaml").write_text(yaml.safe_dump(ours))
    assert main(["animate", "--character", "char2", "--motion", "dab", "--retarget",
                 str(tmp_path / "fair1_reference.yaml"), "--out", str(tmp_path / "g.gif"), "--max-frames", "2",
                 "--json"]) == 0
    assert yaml.safe_load(capsys.readouterr().out)["rig_rules"] == "reference"
    tree["rig_rules"] = "theirs"
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(tree))
    assert main(["animate", "--scene", str(tmp_path / "bad.yaml"), "--out", str(tmp_path / "d.gif")]) != 0
    assert "bad.yaml: rig_rules" in capsys.readouterr().err


def test_a_streamed_scene_writes_the_files_its_kept_frames_give(tmp_path):
    """animate_scene draws one frame at a time into the writers (nothing kept); the GIF is byte for byte the one
    write_gif makes from render_scene's kept frames, and the MP4 has as many frames."""
    import imageio_ffmpeg

    from amateur_drawings.animate.output.gif import write_gif
    from amateur_drawings.animate.scene import animate_scene, load_scene, render_scene

    scene_file = MVC / "multiple_characters_example.yaml"
    result = animate_scene(scene_file, [tmp_path / "s.gif", tmp_path / "s.mp4"], max_frames=12)
    clip = render_scene(load_scene(scene_file), max_frames=12, for_gif=True)
    write_gif(tmp_path / "kept.gif", clip.frames, clip.fps)
    assert (tmp_path / "s.gif").read_bytes() == (tmp_path / "kept.gif").read_bytes()
    assert result.frames == 12 and result.size_wh == (500, 500)
    reader = imageio_ffmpeg.read_frames(str(tmp_path / "s.mp4"), pix_fmt="rgba", bpp=4)
    meta = next(reader)
    assert tuple(meta["size"]) == (500, 500) and sum(1 for _ in reader) == 12


def test_a_six_armed_character_with_a_built_in_motion_takes_the_config_that_fits(tmp_path, capsys, caplog):
    """The built-in dab's own config names two arms; the six-armed character gets six_arms.yaml, picked from its
    skeleton (with a warning naming it) and posed by our rules (its arms fanned); an explicit config that does not
    fit is refused with the ones that do."""
    with caplog.at_level("WARNING"):
        assert main(["animate", "--character", str(SIX_ARMS), "--motion", "dab", "--out", str(tmp_path / "d.gif"),
                     "--max-frames", "3", "--json"]) == 0
    summary = yaml.safe_load(capsys.readouterr().out)
    assert summary["retarget"].endswith("six_arms.yaml") and summary["rig_rules"] == "drawn"
    assert "six_arms.yaml" in caplog.text and "lacks" in caplog.text
    assert main(["animate", "--character", str(SIX_ARMS), "--motion", "dab", "--retarget",
                 str(RETARGET / "fair1_ppf.yaml"), "--out", str(tmp_path / "e.gif")]) != 0
    err = capsys.readouterr().err
    assert "fair1_ppf.yaml: names character joints the skeleton lacks: left_elbow" in err
    assert "retarget configs that fit this skeleton and dab.bvh: " in err and "six_arms.yaml" in err
    # A human character keeps its own default.
    assert main(["animate", "--character", "char1", "--motion", "dab", "--out", str(tmp_path / "f.gif"),
                 "--max-frames", "2", "--json"]) == 0
    assert yaml.safe_load(capsys.readouterr().out)["retarget"] == "fair1"


def test_animate_scene_the_python_twin_of_the_references_render_start(tmp_path, monkeypatch):
    """The calls docs/animation.md shows, as written there."""
    from amateur_drawings.animate import animate_scene

    monkeypatch.chdir(tmp_path)
    result = animate_scene("examples/config/mvc/export_gif_example.yaml", max_frames=50)  # writes ./video.gif
    assert [p.resolve() for p in result.outputs] == [(tmp_path / "video.gif").resolve()]
    assert result.frames == 50 and result.summary()["rig_rules"] == "reference"
    result = animate_scene("examples/config/mvc/interactive_window_example.yaml", ["dab.gif", "dab.mp4"],
                           max_frames=50, rig_rules="drawn")
    assert [p.name for p in result.outputs] == ["dab.gif", "dab.mp4"] and result.summary()["rig_rules"] == "drawn"
    assert all((tmp_path / name).stat().st_size > 0 for name in ("video.gif", "dab.gif", "dab.mp4"))
