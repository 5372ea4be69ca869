"""save_policy / load_policy: weights + JSON config, readable with torch.load(weights_only=True)."""

from __future__ import annotations

import json
import pickletools

import numpy as np
import pytest
import torch

from demosift.data.synthetic import make_demos
from demosift.errors import FormatError
from demosift.policies import (
    ConvPolicy,
    MLPPolicy,
    load_policy,
    read_policy_file,
    save_policy,
    train,
)


@pytest.fixture(scope="module")
def demos():
    return make_demos(8, 20, state_dim=2, image_size=16, seed=0)


@pytest.mark.parametrize("kind", ["mlp", "conv"])
def test_round_trip_gives_the_same_predictions(tmp_path, demos, kind):
    if kind == "mlp":
        policy = MLPPolicy.from_demos(demos, hidden_sizes=(8, 8), seed=2)
    else:
        policy = ConvPolicy.from_demos(demos, conv_channels=3, stride=2, hidden_size=8)
    train(policy, demos, iterations=20)
    path = save_policy(policy, tmp_path / "p.pt", metadata={"note": "unit test", "n": np.int64(3)})
    loaded = load_policy(path)
    assert type(loaded) is type(policy)
    assert loaded.config == policy.config
    assert loaded.metadata == {"note": "unit test", "n": 3}
    np.testing.assert_array_equal(loaded.predict(demos), policy.predict(demos))
    if kind == "mlp":  # the fitted input statistics travel with the weights
        torch.testing.assert_close(loaded.input_mean, policy.input_mean)


def test_file_is_plain_tensors_and_json(tmp_path, demos):
    policy = MLPPolicy.from_demos(demos)
    path = save_policy(policy, tmp_path / "p.pt")
    payload = torch.load(path, weights_only=True)  # no pickled classes needed
    assert payload["format"] == "demosift-policy" and payload["format_version"] == 1
    assert json.loads(payload["config"])["kind"] == "mlp"
    assert all(isinstance(v, torch.Tensor) for v in payload["state_dict"].values())
    # the only globals in the pickle stream are torch's tensor rebuild helpers
    import zipfile

    with zipfile.ZipFile(path) as zf:
        data = zf.read(next(n for n in zf.namelist() if n.endswith("data.pkl")))
    globals_ = {arg for op, arg, _ in pickletools.genops(data) if op.name == "GLOBAL"}
    assert globals_ and all(g.startswith(("torch", "collections OrderedDict")) for g in globals_)
    assert not any("demosift" in g for g in globals_)


def test_bad_files_raise_format_errors(tmp_path, demos):
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a torch file")
    with pytest.raises(FormatError, match="junk.pt"):
        load_policy(junk)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(FormatError, match="not a demosift policy"):
        load_policy(foreign)
    policy = MLPPolicy.from_demos(demos)
    path = save_policy(policy, tmp_path / "p.pt")
    payload = torch.load(path, weights_only=True)
    torch.save({**payload, "format_version": 99}, tmp_path / "future.pt")
    with pytest.raises(FormatError, match="format_version 99"):
        load_policy(tmp_path / "future.pt")
    config = json.loads(payload["config"])
    torch.save({**payload, "config": json.dumps({**config, "state_dim": 5})}, tmp_path / "bad.pt")
    with pytest.raises(FormatError, match="weights do not match"):
        load_policy(tmp_path / "bad.pt")
    with pytest.raises(FileNotFoundError):
        load_policy(tmp_path / "missing.pt")
    assert read_policy_file(path)["config"]["kind"] == "mlp"
