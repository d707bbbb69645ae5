"""Local weight files: checksums, readable state dicts, and loads whose problems name every offending key."""

from __future__ import annotations

from pathlib import Path

import pydantic
import pytest
import torch
from torch import nn

from training.weights import WeightsError, WeightsFile, apply_state_dict, file_sha256, load_state_dict


def _small() -> nn.Module:
    return nn.Sequential(nn.Conv2d(3, 4, 3), nn.BatchNorm2d(4), nn.Conv2d(4, 2, 1))


def _saved(tmp_path: Path, obj, name: str = "weights.pth") -> Path:
    path = tmp_path / name
    torch.save(obj, path)
    return path


def test_loads_a_state_dict_and_verifies_full_and_prefix_checksums(tmp_path):
    model = _small()
    path = _saved(tmp_path, model.state_dict())
    digest = file_sha256(path)
    for sha in (None, digest, digest[:8].upper()):
        state = load_state_dict(WeightsFile(path=path, sha256=sha), what="test weights")
        assert set(state) == set(model.state_dict())
        torch.testing.assert_close(state["0.weight"], model[0].weight.detach())


def test_checksum_mismatch_names_file_expected_and_actual(tmp_path):
    path = _saved(tmp_path, _small().state_dict())
    with pytest.raises(WeightsError) as error:
        load_state_dict(WeightsFile(path=path, sha256="deadbeef"), what="trunk weights")
    message = str(error.value)
    assert "trunk weights" in message and str(path) in message
    assert "expected sha256 deadbeef" in message and file_sha256(path) in message


def test_missing_file_is_named(tmp_path):
    missing = tmp_path / "weights" / "resnet50-0676ba61.pth"
    with pytest.raises(WeightsError, match="resnet50-0676ba61.pth not found"):
        load_state_dict(WeightsFile(path=missing), what="pose trunk weights")


@pytest.mark.parametrize("content", [[1, 2, 3], {"epoch": 3, "lr": 0.1}, {}])
def test_not_a_state_dict(tmp_path, content):
    path = _saved(tmp_path, content)
    with pytest.raises(WeightsError, match="not a state dict"):
        load_state_dict(WeightsFile(path=path), what="weights")


def test_garbage_file_is_not_readable(tmp_path):
    path = tmp_path / "weights.pth"
    path.write_bytes(b"not a zip file at all")
    with pytest.raises(WeightsError, match="cannot be read"):
        load_state_dict(WeightsFile(path=path), what="weights")


def test_sha256_must_be_hex():
    with pytest.raises(pydantic.ValidationError, match="hex"):
        WeightsFile(path="w.pth", sha256="not-a-hash")


def test_apply_lists_missing_unexpected_and_mismatched_keys():
    model = _small()
    state = dict(model.state_dict())
    del state["2.bias"]
    state["extra.weight"] = torch.zeros(1)
    state["0.weight"] = torch.zeros(5, 3, 3, 3)
    with pytest.raises(WeightsError) as error:
        apply_state_dict(model, state, what="detector weights")
    message = str(error.value)
    assert "1 missing keys: 2.bias" in message
    assert "1 unexpected keys: extra.weight" in message
    assert "0.weight (file (5, 3, 3, 3), model (4, 3, 3, 3))" in message


def test_apply_allows_named_missing_and_unexpected_keys():
    source, target = _small(), _small()
    state = {k: v for k, v in source.state_dict().items() if not k.startswith("2.")}
    state["fc.weight"] = torch.zeros(3)
    apply_state_dict(target, state, what="w", allow_missing=("2.",), allow_unexpected=("fc.",))
    torch.testing.assert_close(target[0].weight, source[0].weight)
