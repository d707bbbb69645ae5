"""Image signals and near-duplicates by joined signals, on real drawings and synthetic ones."""

import numpy as np
import pytest

from amateur_drawings.synth import SynthConfig, generate_sample
from amateur_drawings.synth.uploads import character_textures, real_drawing, reupload
from amateur_drawings.images.jpeg import encode_jpeg
from filtering.copy_choice import leader_groups
from filtering.dedup import calibrate_rule, candidate_pairs, pair_features, rule_matches
from filtering.signals import compute_signals, load_signals, tolerant_distance, verified_matches


@pytest.fixture(scope="module")
def copies_folder(tmp_path_factory, sample_data_dir):
    """Two real drawings, each with a rotated, a screen-photographed and a cropped re-upload, two synthetic
    drawings of one generator (alike on the whole, different strokes), and an exact copy of one file."""
    folder = tmp_path_factory.mktemp("copies")
    textures = character_textures(sample_data_dir / "characters")
    names, files = [], {}
    for texture in textures[:2]:
        image, _ = real_drawing(texture, 224)
        files[f"{texture.parent.name}.jpg"] = encode_jpeg(image)
        for number, transform in enumerate(("rotate", "screen_photo", "crop")):
            copy, _ = reupload(np.random.default_rng(number), image, transform)
            files[f"{texture.parent.name}_{transform}.jpg"] = encode_jpeg(copy)
    config = SynthConfig.model_validate({"photo": {"image_long_side_px": 224}})
    for index in range(2):
        files[f"synth{index}.jpg"] = encode_jpeg(generate_sample(index, 5, config).image)
    files["synth0_again.jpg"] = files["synth0.jpg"]
    for name, data in files.items():
        (folder / name).write_bytes(data)
        names.append(name)
    (folder / "broken.jpg").write_bytes(files["synth1.jpg"][:300])
    names.append("broken.jpg")
    entries = [{"file_name": name} for name in names]
    compute_signals(folder, entries, folder / "signals", progress=False)
    record, signals = load_signals(folder / "signals")
    return folder, names, record, signals


def test_signals_report_unreadable_files_and_fingerprint_identical_bytes(copies_folder):
    _, names, record, signals = copies_folder
    assert [f["file_name"] for f in record["failures"]] == ["broken.jpg"]
    row = {name: i for i, name in enumerate(names)}
    assert record["sha256"][row["broken.jpg"]] is None and signals["orb_count"][row["broken.jpg"]] == 0
    assert record["sha256"][row["synth0.jpg"]] == record["sha256"][row["synth0_again.jpg"]]
    assert np.isfinite(signals["statistics"][row["char1.jpg"]]).all()


def test_reuploads_verify_and_different_drawings_do_not(copies_folder):
    _, names, record, signals = copies_folder
    row = {name: i for i, name in enumerate(names)}
    for character in ("char1", "char2"):
        for transform in ("rotate", "screen_photo", "crop"):
            assert verified_matches(signals, row[f"{character}.jpg"], row[f"{character}_{transform}.jpg"]) >= 15, \
                (character, transform)
    others = [("char1.jpg", "char2.jpg"), ("synth0.jpg", "synth1.jpg"), ("char1_rotate.jpg", "char2_rotate.jpg")]
    for first, second in others:
        assert verified_matches(signals, row[first], row[second]) < 12, (first, second)
    rotated = tolerant_distance(signals, np.array([row["char1.jpg"]]), np.array([row["char1_rotate.jpg"]]))
    assert rotated[0] <= 12


def _opencv_ratio_matches(a, b, ratio=0.8):
    import cv2

    matches = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(a, b, k=2)
    good = [m[0] for m in matches if len(m) == 2 and m[0].distance < ratio * m[1].distance]
    return [m.queryIdx for m in good], [m.trainIdx for m in good]


def test_ratio_matches_are_opencvs_brute_force_matches(copies_folder):
    """faiss's flat binary index gives the matches OpenCV's knnMatch gives with the ratio test, on every pair of the
    folder's key points and on descriptors with ties (equal nearest and second-nearest distances)."""
    from filtering.signals import ratio_matches

    _, names, _, signals = copies_folder
    counts = signals["orb_count"]
    readable = [r for r in range(len(names)) if counts[r] >= 8]
    checked = 0
    for first in readable:
        for second in readable:
            a = np.asarray(signals["orb_descriptors"][first, :counts[first]])
            b = np.asarray(signals["orb_descriptors"][second, :counts[second]])
            query, train = ratio_matches(a, b)
            assert (query.tolist(), train.tolist()) == _opencv_ratio_matches(a, b)
            checked += len(query)
    assert checked > 1000
    rng = np.random.default_rng(0)
    b = rng.integers(0, 256, (40, 32), dtype=np.uint8)
    b = np.concatenate([b, b[:10]])  # ties: ten descriptors twice
    a = np.concatenate([b[:20] ^ (rng.random((20, 32)) < 0.02).astype(np.uint8), rng.integers(0, 256, (20, 32), np.uint8)])
    query, train = ratio_matches(a, b)
    assert (query.tolist(), train.tolist()) == _opencv_ratio_matches(a, b)
    assert 0 < len(query) < 20  # the doubled ten tie and fail the test; the other close ones pass


def test_the_calibrated_rule_groups_copies_and_keeps_different_drawings_apart(copies_folder):
    from filtering.config import DedupConfig

    _, names, record, signals = copies_folder
    rows = np.array([i for i, s in enumerate(record["sha256"]) if s is not None])
    pairs = candidate_pairs(signals, record["sha256"], rows, neighbours=8)  # every pair of this small folder
    features = pair_features(signals, record["sha256"], pairs)
    decided = rule_matches(DedupConfig().rule, features)
    drawing = [name.split("_")[0].removesuffix(".jpg") for name in names]
    truth = np.array([drawing[i] == drawing[j] for i, j in pairs])
    assert (decided & ~truth).sum() == 0  # no two different drawings
    groups = {frozenset(members.tolist()) for _, members in leader_groups(pairs[decided], signals["quality"])}
    for group in groups:
        assert len({drawing[r] for r in group}) == 1  # a group never mixes drawings
    for character in ("char1", "char2"):
        # the rotated and the cropped copy each join another upload of their drawing (a photo of a screen may need
        # the embedding too), so at most one upload of each is left unpaired
        uploads = [names.index(f"{character}{suffix}.jpg") for suffix in ("", "_rotate", "_crop", "_screen_photo")]
        grouped = set().union(*groups)
        assert all(names.index(f"{character}{s}.jpg") in grouped for s in ("_rotate", "_crop")), (character, groups)
        assert sum(r in grouped for r in uploads) >= 3
    assert frozenset({names.index("synth0.jpg"), names.index("synth0_again.jpg")}) in groups


def test_leader_groups_do_not_chain_and_keep_the_best_copy():
    # 0 ~ 1 ~ 2 ~ 3 in a chain; 1 is the best copy: 0 and 2 join it, 3 is only close to 2 and stays alone.
    pairs = np.array([[0, 1], [1, 2], [2, 3]])
    quality = np.array([1.0, 5.0, 2.0, 3.0])
    assert [(kept, members.tolist()) for kept, members in leader_groups(pairs, quality)] == [(1, [0, 1, 2])]


def test_rule_clauses_are_or_of_and_and_calibration_meets_its_precision():
    features = {"same_file": np.array([1, 0, 0, 0, 0], np.float32),
                "phash": np.array([0, 5, 30, 6, 40], np.float32),
                "ink_phash": np.array([0, 4, 30, 30, 40], np.float32),
                "matches": np.array([200, 30, 9, 40, 100], np.float32),
                "embedding": np.full(5, np.inf, np.float32)}
    assert rule_matches([{"matches_min": 20, "phash_max": 10}], features).tolist() == [1, 1, 0, 1, 0]
    assert rule_matches([{"same_file_min": 1}, {"ink_phash_max": 4}], features).tolist() == [1, 1, 0, 0, 0]
    truth = np.array([1, 1, 0, 1, 0], bool)
    result = calibrate_rule(features, truth, target_precision=1.0)
    assert rule_matches(result["rule"], features).tolist() == truth.tolist() and result["precision"] == 1.0
    with pytest.raises(ValueError, match="FEATURE_max or FEATURE_min"):
        rule_matches([{"colour_max": 3}], features)


def test_ransac_seed_fits_opencv_for_rows_of_a_large_collection():
    import cv2

    from filtering.signals import ransac_seed

    for first, second in ((2_000, 2_999), (1_700_000, 1_699_999), (0, 1)):
        cv2.setRNGSeed(ransac_seed(first, second))  # raised "integer won't fit into a C int" from row 2,148 on
    assert ransac_seed(5, 7) == ransac_seed(5, 7) != ransac_seed(7, 5)


def test_signals_resume_chunk_by_chunk_and_match_one_pass(copies_folder, tmp_path):
    from filtering.signals import ARRAYS

    images, names, record, signals = copies_folder
    entries = [{"file_name": name} for name in names]
    out = tmp_path / "signals"
    assert compute_signals(images, entries, out, progress=False, chunk_files=4, max_chunks_this_call=1) is None
    assert len(list((out / "parts").glob("*.json"))) == 1  # one chunk done, then "killed"
    assert compute_signals(images, entries, out, progress=False, chunk_files=4, max_chunks_this_call=1) is None
    resumed = compute_signals(images, entries, out, progress=False, chunk_files=4)
    again, arrays = load_signals(out)
    assert resumed["sha256"] == record["sha256"] and again["failures"] == record["failures"]
    for key in ARRAYS:
        assert np.array_equal(arrays[key], signals[key], equal_nan=True), key
    assert not list((out / "parts").iterdir())  # the parts are gone once assembled


def test_whole_image_embedding_is_a_pair_feature_and_a_candidate_source(copies_folder):
    _, names, record, signals = copies_folder
    rows = np.array([i for i, s in enumerate(record["sha256"]) if s is not None])
    rng = np.random.default_rng(0)
    boxes = rng.normal(size=(len(names), 8)).astype(np.float32)  # every box crop far from every other
    whole = boxes.copy()
    first, second = names.index("synth0.jpg"), names.index("synth0_again.jpg")
    whole[second] = whole[first] + 0.001  # the whole images of two uploads agree
    pairs = candidate_pairs(signals, record["sha256"], rows, neighbours=1, embeddings=boxes, whole_embeddings=whole)
    assert [min(first, second), max(first, second)] in pairs.tolist()
    features = pair_features(signals, record["sha256"], pairs, boxes, 1.0, whole, 0.5)
    at = pairs.tolist().index([min(first, second), max(first, second)])
    assert features["whole_embedding"][at] < 0.05 < features["embedding"][at]
    assert rule_matches([{"whole_embedding_max": 0.1}], features).sum() >= 1
    assert np.isinf(pair_features(signals, record["sha256"], pairs)["whole_embedding"]).all()
    chunked = pair_features(signals, record["sha256"], pairs, boxes, 1.0, whole, 0.5, chunk_pairs=3)
    assert all(np.array_equal(chunked[name], features[name]) for name in features)  # chunks change nothing


def test_copy_quality_prefers_the_original_to_an_upscaled_or_screen_copy(copies_folder):
    import cv2

    from amateur_drawings.images.load import load_image
    from amateur_drawings.synth.config import SynthConfig
    from amateur_drawings.synth.generate import generate_sample
    from filtering.signals import analysis_size, copy_quality, image_statistics, load_signals

    folder, names, _, _ = copies_folder

    def score(rgb):
        return copy_quality(rgb, image_statistics(analysis_size(rgb), rgb.shape[1], rgb.shape[0])[1])

    def prefers_original(original):
        upscaled = cv2.resize(original, None, fx=1.5, fy=1.5, interpolation=cv2.INTER_CUBIC)
        bezel = cv2.copyMakeBorder(cv2.resize(original, None, fx=0.9, fy=0.9), 12, 12, 12, 12,
                                   cv2.BORDER_CONSTANT, value=(20, 20, 20))
        bezel = cv2.resize(bezel, original.shape[1::-1])
        return score(original) > score(upscaled), score(original) > score(bezel)

    # The real drawings (the judge): always.
    for character in ("char1", "char2"):
        assert prefers_original(load_image(folder / f"{character}.jpg")) == (True, True), character
        quality = load_signals(folder / "signals")[1]["quality"]
        assert quality[names.index(f"{character}.jpg")] > quality[names.index(f"{character}_screen_photo.jpg")]
    # Generator pages (faint pencil, drawn objects, cards: some have as little fine detail as an upscale): the
    # original wins against its 1.5x upscale on 14 of these 16 and against its bezel copy on all (measured on
    # 40b55d9); fewer is a regression of copy_quality.
    config = SynthConfig.model_validate({"photo": {"image_long_side_px": 224}})
    results = []
    for seed in (5, 6):
        for index in range(8):
            jpeg = cv2.imdecode(cv2.imencode(".jpg", generate_sample(index, seed, config).image[..., ::-1])[1], 1)
            results.append(prefers_original(jpeg[..., ::-1]))
    assert sum(upscale for upscale, _ in results) >= 14, results
    assert all(bezel for _, bezel in results), results


def test_best_copy_is_the_uncropped_original_and_always_a_duplicate_of_every_member(copies_folder):
    from filtering.copy_choice import best_copies

    _, names, _, signals = copies_folder
    for character in ("char1", "char2"):
        original, cropped = names.index(f"{character}.jpg"), names.index(f"{character}_crop.jpg")
        pair = np.array([[min(original, cropped), max(original, cropped)]])
        quality = signals["quality"].copy()
        quality[cropped] = quality[original] + 0.1  # the crop alone would win by a hair
        group = [(cropped, np.array(sorted([original, cropped])))]
        assert best_copies(group, pair, {**signals, "quality": quality})[0][0] == original
    # a member that is not a duplicate of every other member never becomes the kept copy
    quality = np.zeros(len(names), np.float32)
    quality[2] = 100.0
    group = [(0, np.array([0, 1, 2]))]
    assert best_copies(group, np.array([[0, 1], [0, 2]]), {**signals, "quality": quality})[0][0] == 0


def test_kept_copy_is_the_original_that_agrees_with_every_copy_not_a_sharper_edited_one(copies_folder, tmp_path,
                                                                                          sample_data_dir):
    # char1, three of its re-uploads, and four_legs: char1 with two legs drawn on (an edited copy, more strokes)
    from filtering.copy_choice import best_copies, copy_group_terms

    folder, _, _, _ = copies_folder
    names = ["char1.jpg", "char1_rotate.jpg", "char1_crop.jpg", "char1_screen_photo.jpg", "four_legs.jpg"]
    for name in names[:4]:
        (tmp_path / name).write_bytes((folder / name).read_bytes())
    edited, _ = real_drawing(sample_data_dir / "reference_configs" / "characters" / "four_legs" / "texture.png", 224)
    (tmp_path / "four_legs.jpg").write_bytes(encode_jpeg(edited))
    compute_signals(tmp_path, [{"file_name": n} for n in names], tmp_path / "signals", progress=False)
    _, signals = load_signals(tmp_path / "signals")
    pairs = np.array([[i, j, verified_matches(signals, i, j)] for i in range(5) for j in range(i + 1, 5)], np.float64)
    assert (pairs[:, 2] > 0).all()
    # a pair counts the same for both its members, with or without the rule's counts
    assert copy_group_terms(signals, 4, [0])["matches"] == copy_group_terms(signals, 0, [4])["matches"] == pairs[3, 2]
    quality = signals["quality"].copy()
    quality[4] = quality[:4].max() + 0.5  # the edited copy scores sharper than every copy of the original
    group = [(4, np.arange(5))]
    assert best_copies(group, pairs, {**signals, "quality": quality})[0][0] == 0
    assert best_copies(group, pairs, {**signals, "quality": quality}, agreement_weight=0.0)[0][0] == 4


def test_embedding_alone_is_the_best_recall_of_one_bound_at_the_target_precision():
    from filtering.calibrate import embedding_alone

    features = {"embedding": np.array([0.1, 0.2, 0.3, 0.4, 0.5], np.float32),
                "whole_embedding": np.full(5, np.inf, np.float32)}
    truth = np.array([True, True, False, True, True])
    report = embedding_alone(features, truth, true_pairs=5, target_precision=0.75)
    assert report == {"embedding": {"recall": 0.8, "bound": 0.5}}  # 4 of 5 at precision 0.8; inf is no feature
    assert embedding_alone(features, truth, 5, 1.0)["embedding"] == {"recall": 0.4, "bound": pytest.approx(0.2)}
    decided = np.array([True, False, False, True, True])
    assert embedding_alone(features, truth, 5, 0.75, decided)["embedding"]["beyond_rule"] == 1  # pair 1


@pytest.fixture(scope="module")
def turned_folder(tmp_path_factory, sample_data_dir):
    """The three real drawings, each with copies turned by 90, 180 and 270 degrees and by a few degrees, and
    cropped."""
    folder = tmp_path_factory.mktemp("turned")
    names = []
    for texture in character_textures(sample_data_dir / "characters"):
        image, _ = real_drawing(texture, 224)
        copies = {"": image}
        for number, transform in enumerate(("rotate_90", "rotate_180", "rotate_270", "rotate", "crop")):
            copies[f"_{transform}"] = reupload(np.random.default_rng(number), image, transform)[0]
        for suffix, copy in copies.items():
            name = f"{texture.parent.name}{suffix}.jpg"
            (folder / name).write_bytes(encode_jpeg(copy))
            names.append(name)
    compute_signals(folder, [{"file_name": name} for name in names], folder / "signals", progress=False)
    record, signals = load_signals(folder / "signals")
    return names, record, signals


def test_right_angle_copies_are_found_like_other_copies_and_the_upright_original_is_kept(turned_folder):
    from filtering.config import CALIBRATED_RULE
    from filtering.copy_choice import best_copies

    names, record, signals = turned_folder
    rows = np.arange(len(names))
    candidates = candidate_pairs(signals, record["sha256"], rows, 2)
    decided = rule_matches(list(CALIBRATED_RULE), pair_features(signals, record["sha256"], candidates))
    drawing = [name.split("_")[0].removesuffix(".jpg") for name in names]
    duplicates = candidates[decided]
    assert all(drawing[i] == drawing[j] for i, j in duplicates)  # no pair across drawings
    found = {(int(i), int(j)) for i, j in duplicates}
    for character in ("char1", "char2", "char3"):
        original = names.index(f"{character}.jpg")
        for turn in ("rotate_90", "rotate_180", "rotate_270", "rotate", "crop"):
            copy = names.index(f"{character}_{turn}.jpg")
            assert (min(original, copy), max(original, copy)) in found, (character, turn)
    groups = best_copies(leader_groups(duplicates, signals["quality"]), duplicates, signals)
    assert sorted(names[kept] for kept, _ in groups) == ["char1.jpg", "char2.jpg", "char3.jpg"]
    assert all(len(members) == 6 for _, members in groups)
    # by quality alone a copy turned by a right angle can win (it lost no pixel, and JPEG noise reads as sharpness):
    # the orientation term keeps the upright original even when the turned copies score higher
    quality = signals["quality"].copy()
    for kept, members in groups:
        quality[[m for m in members if "_rotate_" in names[m]]] = quality[kept] + 0.2
    again = best_copies(leader_groups(duplicates, quality), duplicates, {**signals, "quality": quality})
    assert sorted(names[kept] for kept, _ in again) == ["char1.jpg", "char2.jpg", "char3.jpg"]


def test_signals_killed_while_replacing_their_arrays_leave_no_record_over_a_mix(copies_folder, tmp_path, monkeypatch):
    """The arrays of a folder's earlier signals are replaced one by one: a kill between two leaves no
    ``signals.json`` (the stage runs again from its parts), never the old record over old and new arrays."""
    import os

    from filtering.signals import ARRAYS

    images, names, record, signals = copies_folder
    out = tmp_path / "signals"
    compute_signals(images, [{"file_name": name} for name in names[:5]], out, progress=False, chunk_files=4)
    real_replace, replaced = os.replace, []

    def killed_after_one_array(source, target):
        if str(target).endswith(".npy"):
            if replaced:
                raise KeyboardInterrupt("killed")
            replaced.append(target)
        real_replace(source, target)

    monkeypatch.setattr(os, "replace", killed_after_one_array)
    with pytest.raises(KeyboardInterrupt):
        compute_signals(images, [{"file_name": name} for name in names], out, progress=False, chunk_files=4)
    monkeypatch.setattr(os, "replace", real_replace)
    left = load_signals(out, required=False)
    assert left is None or all(len(array) == left[0]["num_rows"] for array in left[1].values())
    assert compute_signals(images, [{"file_name": name} for name in names], out, progress=False,
                           chunk_files=4)["sha256"] == record["sha256"]
    _, arrays = load_signals(out)
    for key in ARRAYS:
        assert np.array_equal(arrays[key], signals[key], equal_nan=True), key
    assert not [path.name for path in out.iterdir() if ".tmp" in path.name or ".partial" in path.name]
