import numpy as np
import pytest
import torch
import torch.nn.functional as F

from filtering.config import EmbedModelConfig, MocoConfig
from filtering.embed_model import ContrastiveModel, TwoViewTransform, moco_loss, nt_xent_loss
from filtering.embed_train import CHECKPOINT_FILE, FAILURES_FILE, train_embedding
from filtering.items import list_items
from tests.filtering.conftest import tiny_train_config


def naive_nt_xent(z1, z2, temperature):
    z = [F.normalize(v, dim=0) for v in torch.cat([z1, z2])]
    n, batch = len(z), len(z1)
    total = 0.0
    for i in range(n):
        positive = (i + batch) % n
        denominator = sum(torch.exp(torch.dot(z[i], z[k]) / temperature) for k in range(n) if k != i)
        total += -torch.log(torch.exp(torch.dot(z[i], z[positive]) / temperature) / denominator)
    return total / n


def test_nt_xent_matches_a_direct_loop():
    generator = torch.Generator().manual_seed(0)
    z1, z2 = torch.randn(4, 8, generator=generator), torch.randn(4, 8, generator=generator)
    for temperature in (0.1, 0.5, 1.0):
        assert torch.allclose(nt_xent_loss(z1, z2, temperature), naive_nt_xent(z1, z2, temperature), atol=1e-5)


def test_nt_xent_is_low_when_views_agree():
    z = torch.randn(6, 8)
    assert nt_xent_loss(z, z, 0.1) < nt_xent_loss(z, torch.randn(6, 8), 0.1)


def test_moco_loss_matches_a_direct_loop():
    q, k, queue = torch.randn(3, 5), torch.randn(3, 5), F.normalize(torch.randn(7, 5), dim=1)
    expected = 0.0
    for i in range(3):
        qi, ki = F.normalize(q[i], dim=0), F.normalize(k[i], dim=0)
        logits = torch.cat([torch.dot(qi, ki)[None], queue @ qi]) / 0.2
        expected += -torch.log_softmax(logits, 0)[0]
    assert torch.allclose(moco_loss(q, k, queue, 0.2), expected / 3, atol=1e-5)


def test_moco_model_fills_its_queue_and_extracts_trunk_features():
    model = ContrastiveModel(EmbedModelConfig(trunk="tiny", projection_hidden_dim=16, projection_dim=8),
                             MocoConfig(enabled=True, queue_size=16))
    views = torch.randn(4, 3, 32, 32), torch.randn(4, 3, 32, 32)
    before = model.queue.clone()
    loss = model.loss(*views, temperature=0.2)
    assert torch.isfinite(loss)
    assert int(model.queue_pointer) == 8 and not torch.equal(before[:8], model.queue[:8])
    assert model.features(views[0]).shape == (4, 128)  # pooled trunk features, not the projection


def test_two_views_differ_and_have_the_training_resolution():
    from filtering.config import AugmentConfig

    image = (np.random.default_rng(0).random((50, 40, 3)) * 255).astype(np.uint8)
    first, second = TwoViewTransform(AugmentConfig(resolution_px=24, perspective_prob=1.0))(image)
    assert first.shape == second.shape == (3, 24, 24) and not torch.equal(first, second)


def test_training_resumes_after_an_interruption_to_the_same_model(tiny_stream, tmp_path):
    items = list_items(tiny_stream)
    config = tiny_train_config()
    whole = train_embedding(config, tiny_stream, items, tmp_path / "whole", progress=False)
    assert train_embedding(config, tiny_stream, items, tmp_path / "split", max_steps_this_call=2,
                           progress=False) is None
    assert torch.load(tmp_path / "split" / CHECKPOINT_FILE, weights_only=False)["trainer"]["iteration"] == 2
    resumed = train_embedding(config, tiny_stream, items, tmp_path / "split", progress=False)
    first, second = torch.load(whole, weights_only=False), torch.load(resumed, weights_only=False)
    for key, value in first["trunk_state"].items():
        assert torch.allclose(value.float(), second["trunk_state"][key].float(), atol=1e-5), key
    assert first["fingerprint"] == second["fingerprint"]


def test_training_reports_unreadable_images_and_refuses_another_config(tiny_stream, tmp_path):
    import json

    from amateur_drawings.errors import ConfigError

    items = list_items(tiny_stream)
    train_embedding(tiny_train_config(steps=1), tiny_stream, items, tmp_path, progress=False)
    failures = json.loads((tmp_path / FAILURES_FILE).read_text())
    assert len(failures) == 2 and all("truncated" in f["error"] or "corrupt" in f["error"] or f["error"]
                                      for f in failures)
    with pytest.raises(ConfigError, match="another embed config"):
        train_embedding(tiny_train_config(steps=1, temperature=0.5), tiny_stream, items, tmp_path, progress=False)


def test_training_runs_on_the_one_trainer_with_label_free_validation(tiny_stream, tmp_path):
    import json

    from filtering.embed_train import ContrastiveTask, load_training_crops
    from training.trainer import Task

    items = list_items(tiny_stream)
    model = train_embedding(tiny_train_config(steps=3, eval_every_steps=2, log_every_steps=1), tiny_stream, items,
                            tmp_path, progress=False)
    assert model is not None and model.exists()
    records = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in records if r["kind"] == "train"] == [1, 2, 3]
    validation = [r for r in records if r["kind"] == "val"]
    assert [r["iteration"] for r in validation] == [2, 3]
    assert 0.0 <= validation[-1]["view_top1"] <= 1.0 and validation[-1]["positive_distance_median"] >= 0
    for name in ("latest.pth", "best.pth", "results.json", "config.resolved.yaml", "environment.json"):
        assert (tmp_path / name).exists(), name
    crops, _ = load_training_crops(tiny_stream, items, 40, 0.05, progress=False)
    task = ContrastiveTask(tiny_train_config(), crops)
    for attribute in ("name", "primary_metric", "build_model", "train_dataset", "collate", "loss", "evaluate",
                      "export"):
        assert hasattr(task, attribute), attribute  # the trainer's Task protocol
    assert Task is not None
    dataset = task.train_dataset()
    assert len(dataset) % 4 == 0 and len(dataset) >= len(crops)  # whole batches: the last one wraps around


def test_non_finite_loss_stops_training_naming_the_iteration(tiny_stream, tmp_path):
    from training.trainer import TrainingError

    items = list_items(tiny_stream)
    with pytest.raises(TrainingError, match="non-finite loss"):
        train_embedding(tiny_train_config(steps=3, learning_rate=1e30), tiny_stream, items, tmp_path, progress=False)


def test_reupload_augmentations_turn_and_photograph_a_screen_deterministically():
    import numpy as np
    import torch

    from filtering.config import AugmentConfig
    from filtering.embed_model import ScreenPhoto, TwoViewTransform

    image = np.full((48, 40, 3), 230, np.uint8)
    image[10:38, 18:22] = 20  # a stroke
    config = AugmentConfig(resolution_px=32, rotation_prob=1.0, rotation_deg=10, screen_prob=1.0, blur_prob=0.0,
                           color_jitter_prob=0.0, grayscale_prob=0.0, flip_prob=0.0, min_crop_scale=1.0)
    torch.manual_seed(3)
    first = TwoViewTransform(config)(image)
    torch.manual_seed(3)
    again = TwoViewTransform(config)(image)
    assert all(torch.equal(a, b) for a, b in zip(first, again)) and first[0].shape == (3, 32, 32)
    assert not torch.equal(first[0], first[1])
    torch.manual_seed(0)
    screen = ScreenPhoto()(torch.from_numpy(image).permute(2, 0, 1).contiguous())
    assert screen.dtype == torch.uint8 and (screen.float() - torch.from_numpy(image).permute(2, 0, 1)).abs().mean() > 2


def test_a_gpu_config_is_refused_on_a_cpu_before_anything_is_loaded_with_the_time_it_would_take(tmp_path, caplog):
    from pathlib import Path

    from amateur_drawings.config import load_config
    from amateur_drawings.errors import ConfigError
    from filtering.config import FilterRunConfig
    from filtering.embed_train import check_cpu_time

    paper = Path(__file__).resolve().parents[2] / "configs" / "filter" / "paper.yaml"
    # the paper's ResNet-50, MoCo, 20,000 steps of 256 (at 32 px, so that the measured step is quick here)
    config = load_config(paper, FilterRunConfig, ["embed.device=cpu", "embed.augment.resolution_px=32"]).model.embed
    assert config.model.trunk == "resnet50" and config.steps == 20000 and config.batch_size == 256
    # refused before the images are read (no items: loading them would fail otherwise) and before any step
    with pytest.raises(ConfigError, match=r"20,000 steps of 256 images \(resnet50 at 32 px, MoCo\) on this CPU: "
                                          r"about [0-9.]+ s a step \(measured on 2 images, scaled to the batch\), "
                                          r".* this config is a GPU job\. On a CPU use configs/filter/uploads_cpu\.yaml"):
        train_embedding(config, tmp_path, [], tmp_path / "train", progress=False)
    assert not (tmp_path / "train" / CHECKPOINT_FILE).exists()
    # allowed, it says the same before it starts
    tiny = tiny_train_config(device="cpu")
    with caplog.at_level("WARNING", logger="filtering.embed_train"):
        total_s = check_cpu_time(tiny)
    assert total_s > 0 and "4 steps of 4 images (tiny at 32 px) on this CPU: about" in caplog.text
    with pytest.raises(ConfigError, match="over embed.max_cpu_hours"):
        check_cpu_time(tiny.model_copy(update={"max_cpu_hours": total_s / 3600 / 1000}))
