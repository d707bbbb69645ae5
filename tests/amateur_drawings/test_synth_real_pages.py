"""Page content and photo conditions of real uploads the generator draws (issue 20, parts 1-2): other drawn things
as large as the figure, several figures, faint strokes, index cards on white desks, a strip of table beside a sheet
that fills the frame."""

from __future__ import annotations

import numpy as np

from amateur_drawings.synth import SynthConfig
from amateur_drawings.synth.sample import generate_sample


def _config(**sections) -> SynthConfig:
    base = {"photo": {"image_long_side_px": 256}}
    for key, value in sections.items():
        base.setdefault(key, {}).update(value)
    return SynthConfig.model_validate(base)


def test_objects_as_large_as_the_figure_are_drawn_beside_it_and_are_not_figures():
    import cv2

    from amateur_drawings.synth.page import render_page

    quiet = {"scene_prob": 0.0, "eraser_marks_prob": 0.0, "smudge_prob": 0.0}
    figure = {"second_figure_prob": 0.0, "small_figure_prob": 1.0}
    with_objects = _config(page={**quiet, "objects_prob": 1.0}, figure=figure, strokes={"faint_prob": 0.0})
    without = _config(page={**quiet, "objects_prob": 0.0}, figure=figure, strokes={"faint_prob": 0.0})
    drawn, large = [], 0
    for index in range(6):
        a = render_page(np.random.default_rng(index), with_objects, 300, 420)
        b = render_page(np.random.default_rng(index), without, 300, 420)
        assert len(a.figures) == len(b.figures) == 1  # objects are never figures
        np.testing.assert_array_equal(a.figures[0].footprint, b.figures[0].footprint)
        objects = [name for name in a.attributes["scene"] if name.startswith("object_")]
        drawn += objects
        # The objects are the ink the page without them lacks, all outside the figure, some as tall as half of it.
        extra = (np.abs(a.rgb - b.rgb).max(axis=2) > 0.15).astype(np.uint8)
        x, y, w, h = cv2.boundingRect(a.figures[0].footprint)
        assert not extra[y + 2:y + h - 2, x + 2:x + w - 2].any()
        count, _, stats, _ = cv2.connectedComponentsWithStats(cv2.dilate(extra, np.ones((9, 9), np.uint8)))
        large += bool(objects) and count > 1 and stats[1:, cv2.CC_STAT_HEIGHT].max() >= 0.4 * h
    assert len(drawn) >= 6 and len(set(drawn)) >= 3
    assert large >= 3


def test_index_cards_lie_on_white_desks_and_a_full_sheet_can_leave_a_strip_of_table():
    cards = _config(photo={"framing_weights": {"whole_page": 0, "page_fills_frame": 0, "close_crop": 0,
                                               "card_on_desk": 1}})
    for index in range(4):
        sample = generate_sample(index, 2, cards)
        assert sample.attributes["framing"] == "card_on_desk" and sample.attributes["table"] == "white"
        corners = np.concatenate([sample.image[:6, :6].reshape(-1, 3), sample.image[-6:, -6:].reshape(-1, 3)])
        height, width = sample.image.shape[:2]
        card = np.median(sample.image[height // 3:2 * height // 3, width // 3:2 * width // 3])
        # A white desk, not a dark table: the corners about as light as the card (the light falls off to them).
        assert corners.mean() / card > 0.6, (corners.mean(), card)
    filled = _config(photo={"framing_weights": {"whole_page": 0, "page_fills_frame": 1, "close_crop": 0,
                                                "card_on_desk": 0}})
    tables = [generate_sample(index, 6, filled).attributes["nuisances"]["table"] for index in range(16)]
    assert any(tables) and not all(tables)  # mostly the sheet alone, sometimes a strip of table


def test_faint_pencil_pages_are_lighter():
    from amateur_drawings.synth.page import render_page

    pencil = {"medium_weights": {"crayon": 0, "marker": 0, "pencil": 1, "pen": 0}}
    faint = _config(strokes={**pencil, "faint_prob": 1.0}, page={"eraser_marks_prob": 0.0, "smudge_prob": 0.0})
    plain = _config(strokes={**pencil, "faint_prob": 0.0}, page={"eraser_marks_prob": 0.0, "smudge_prob": 0.0})
    for index in range(3):
        a = render_page(np.random.default_rng(index), faint, 300, 420)
        b = render_page(np.random.default_rng(index), plain, 300, 420)
        assert a.attributes["faint_strokes"] and not b.attributes["faint_strokes"]
        ink = b.rgb.min(axis=2) < 0.6  # the plain page's strokes
        assert a.rgb.min(axis=2)[ink].mean() > b.rgb.min(axis=2)[ink].mean() + 0.08
    assert "faint_strokes" in generate_sample(0, 1, faint).attributes["nuisances"]


def test_several_figures_and_stick_figures_are_in_the_default_mix():
    config = SynthConfig()
    assert config.figure.second_figure_prob >= 0.2 and config.figure.style_weights.stick >= 0.15
    counts = [len(generate_sample(index, 1, _config()).figures) for index in range(20)]
    assert 2 in counts


def test_hard_negatives_are_pages_without_a_figure_and_leave_every_other_page_as_it_was(tmp_path):
    """Blank pages and pages of scenery only (issue 20, part 2): no annotation, ink on scenery pages, nothing on
    blank ones but the paper's own marks; turning them on changes no page that keeps its figure; models build's
    recipe turns them on and trains the detector on them."""
    import json

    from amateur_drawings.config import load_config
    from amateur_drawings.synth import write_dataset
    from training.models_build import DEFAULT_CONFIG, ModelsBuildConfig

    negatives = _config(page={"blank_page_prob": 0.3, "scenery_page_prob": 0.4})
    plain = _config()
    kinds = {}
    for index in range(10):
        sample, same = generate_sample(index, 2, negatives), generate_sample(index, 2, plain)
        kind = kinds.setdefault(sample.attributes["page_kind"], [])
        kind.append(index)
        if sample.attributes["page_kind"] == "figure":
            np.testing.assert_array_equal(sample.image, same.image)
            assert len(sample.figures) == len(same.figures) >= 1
            continue
        assert sample.figures == () and sample.attributes["num_figures"] == 0
        scene = sample.attributes["scene"]
        assert (scene == []) == (sample.attributes["page_kind"] == "blank")
    assert set(kinds) == {"figure", "blank", "scenery"}, kinds
    annotations = write_dataset(tmp_path / "data", 10, seed=2, config=negatives, progress=False)
    coco = json.loads(annotations.read_text())
    annotated = {record["image_id"] for record in coco["annotations"]}
    kind_of = {image["id"]: image["attributes"]["page_kind"] for image in coco["images"]}
    assert {kind_of[i] for i in annotated} == {"figure"} and len(coco["images"]) == 10
    assert sum(kind != "figure" for kind in kind_of.values()) == len(kinds["blank"]) + len(kinds["scenery"])
    recipe = load_config(DEFAULT_CONFIG, ModelsBuildConfig).model
    page = recipe.data.synth_config().page
    assert page.blank_page_prob > 0 and page.scenery_page_prob > 0
    assert "task.train_on_empty_images=true" in recipe.detector.overrides
