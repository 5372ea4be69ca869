"""MLPPolicy / ConvPolicy and the training loop: bounds, seeding, determinism, learning."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from demosift.data.synthetic import make_demos
from demosift.errors import ConfigError, DatasetError
from demosift.policies import (
    ConvPolicy,
    MLPPolicy,
    Policy,
    TrainConfig,
    batch_schedule,
    build_policy,
    fit_policies,
    train,
)
from demosift.policies.training import training_frames


@pytest.fixture(autouse=True)
def _one_thread():
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture(scope="module")
def demos():
    return make_demos(16, 30, seed=0)


@pytest.fixture(scope="module")
def image_demos():
    # two state dimensions, both drawn in the image: the image determines the action
    return make_demos(16, 30, state_dim=2, image_size=20, seed=1)


def small_conv(d, **kw):
    return ConvPolicy.from_demos(d, conv_channels=4, kernel_size=5, stride=2, hidden_size=32, **kw)


def weights(policy):
    return {k: v.clone() for k, v in policy.state_dict().items()}


def test_outputs_stay_inside_an_asymmetric_action_box():
    policy = MLPPolicy(3, 2, action_low=[-0.5, 2.0], action_high=[1.5, 3.0], seed=0)
    with torch.no_grad():
        policy.net[-1].weight.mul_(1e4)  # saturate tanh
    out = policy.predict(np.random.default_rng(0).normal(0, 100, size=(500, 3)))
    assert out.shape == (500, 2) and out.dtype == np.float32
    assert np.all(out[:, 0] >= -0.5) and np.all(out[:, 0] <= 1.5)
    assert np.all(out[:, 1] >= 2.0) and np.all(out[:, 1] <= 3.0)
    with torch.no_grad():  # both ends of the box are reachable
        policy.net[-1].weight.zero_()
        policy.net[-1].bias.copy_(torch.tensor([-50.0, 50.0]))
    np.testing.assert_allclose(policy.predict(np.zeros((1, 3)))[0], [-0.5, 3.0], atol=1e-6)


def test_conv_outputs_are_bounded_and_images_are_normalised_inside(image_demos):
    policy = small_conv(image_demos)
    images = image_demos.frames("image")
    out = policy.predict(images)
    assert np.all(np.abs(out) <= 1.0)
    # uint8 in, the module scales: the same images as floats 0..255 give the same output
    np.testing.assert_allclose(policy.predict(images.astype(np.float32)), out, atol=1e-6)


def test_weights_are_seeded_and_global_rng_untouched():
    state = torch.random.get_rng_state()
    a, b, c = MLPPolicy(4, 2, seed=7), MLPPolicy(4, 2, seed=7), MLPPolicy(4, 2, seed=8)
    assert torch.equal(torch.random.get_rng_state(), state)
    assert all(torch.equal(x, y) for x, y in zip(a.parameters(), b.parameters()))
    assert not torch.equal(a.net[0].weight, c.net[0].weight)
    a.reset_parameters(8)
    assert torch.equal(a.net[0].weight, c.net[0].weight)


def test_training_is_bit_identical_for_the_same_seed(demos, image_demos):
    for make, data in (
        (lambda d: MLPPolicy.from_demos(d, seed=3), demos),
        (small_conv, image_demos),
    ):
        runs = []
        for _ in range(2):
            policy = make(data)
            result = train(policy, data, iterations=40, batch_size=16, seed=11)
            runs.append((weights(policy), result.loss_curve))
        (w1, c1), (w2, c2) = runs
        assert w1.keys() == w2.keys()
        assert all(torch.equal(w1[k], w2[k]) for k in w1)
        np.testing.assert_array_equal(c1, c2)
    other = MLPPolicy.from_demos(demos, seed=3)
    train(other, demos, iterations=40, batch_size=16, seed=12)
    assert not torch.equal(other.net[0].weight, MLPPolicy.from_demos(demos, seed=3).net[0].weight)


def test_mlp_learns_the_demonstrated_behaviour(demos):
    policy = MLPPolicy.from_demos(demos)
    untrained = float(((policy.predict(demos) - demos.actions) ** 2).sum(1).mean())
    result = train(policy, demos, iterations=400)
    assert result.loss_curve.shape == (400,)
    assert result.training_error < 0.05 * untrained
    direct = float(((policy.predict(demos) - demos.actions) ** 2).sum(1).mean())
    assert result.training_error == pytest.approx(direct, rel=1e-5)
    assert result.n_frames == demos.n_frames and result.frames_per_second > 0
    # input statistics were fitted on the training frames and live in the policy
    np.testing.assert_allclose(policy.input_mean.numpy(), demos.frames("state").mean(0), atol=1e-5)
    assert "input_std" in policy.state_dict()


def test_conv_learns_from_images(image_demos):
    policy = small_conv(image_demos)
    variance = float(((image_demos.actions - image_demos.actions.mean(0)) ** 2).sum(1).mean())
    result = train(policy, image_demos, iterations=300, batch_size=32)
    assert result.training_error < 0.2 * variance


def test_train_on_selected_rows_only(demos):
    rows = np.arange(100)
    policy = MLPPolicy.from_demos(demos)
    result = train(policy, demos, iterations=5, rows=rows)
    assert result.n_frames == 100
    np.testing.assert_allclose(
        policy.input_mean.numpy(), demos.frames("state")[rows].mean(0), atol=1e-5
    )


def test_act_accepts_observation_dicts_and_bare_frames(demos, image_demos):
    policy = MLPPolicy.from_demos(demos)
    state = demos.frames("state")[0]
    a = policy.act({"state": state, "image": np.zeros((4, 4, 3), np.uint8)})
    assert a.shape == (2,) and a.dtype == np.float32
    np.testing.assert_array_equal(a, policy.act(state))
    with pytest.raises(KeyError, match="reads 'state'"):
        policy.act({"image": np.zeros((4, 4, 3), np.uint8)})
    conv = small_conv(image_demos)
    assert conv.act({"image": image_demos.frames("image")[0]}).shape == (2,)


def test_wrong_observations_raise_dataset_errors(demos, image_demos):
    with pytest.raises(DatasetError, match="image"):
        train(ConvPolicy(20), demos, iterations=1)
    with pytest.raises(DatasetError, match="expects 32 x 32 x 3"):
        train(ConvPolicy(32), image_demos, iterations=1)
    with pytest.raises(DatasetError, match="length 7"):
        train(MLPPolicy(7), demos, iterations=1)
    with pytest.raises(ConfigError):
        MLPPolicy(4, 2, action_low=[1, 1], action_high=[0, 2])
    with pytest.raises(ConfigError, match="iterations"):
        TrainConfig(iterations=0)


def test_build_policy_auto_picks_conv_for_images(demos, image_demos):
    assert isinstance(build_policy("auto", image_demos), ConvPolicy)
    assert isinstance(build_policy("auto", demos), MLPPolicy)
    with pytest.raises(ConfigError, match="Did you mean .conv."):
        build_policy("cnv", demos)


def test_batch_schedule_covers_every_row_once_per_pass():
    order = batch_schedule(50, iterations=10, batch_size=10, seed=0)
    assert order.shape == (10, 10)
    for p in range(2):
        assert sorted(order[5 * p : 5 * p + 5].ravel()) == list(range(50))
    assert batch_schedule(5, 3, 64, 0).shape == (3, 5)  # small sets: the whole set each step


class TanhNet(Policy):
    """A policy with no hand-batched ensemble: exercises the generic vmap path."""

    kind = "tanhnet"

    def __init__(self, state_dim, action_dim=2, *, seed=0):
        self.state_dim = state_dim
        super().__init__(action_dim, seed=seed)

    def _build(self):
        self.body = nn.Sequential(nn.Linear(self.state_dim, 16), nn.Tanh(), nn.Linear(16, 2))

    def features(self, obs):
        return self.body(obs)


@pytest.mark.parametrize("kind", ["mlp", "conv", "vmap"])
def test_ensemble_training_matches_sequential(kind, demos, image_demos):
    data = image_demos if kind == "conv" else demos
    template = {
        "mlp": lambda: MLPPolicy.from_demos(demos),
        "conv": lambda: small_conv(image_demos),
        "vmap": lambda: TanhNet(4),
    }[kind]()
    x, y = training_frames(template, data)
    rows = [np.arange(k * 50, data.n_frames) for k in range(4)]
    cfg = TrainConfig(iterations=30, batch_size=16)
    trained = {}
    for backend in ("sequential", "ensemble"):
        policies = [template.clone(seed=k) for k in range(4)]
        curves = fit_policies(policies, x, y, rows, [0, 1, 2, 3], cfg, backend=backend)
        trained[backend] = (policies, curves)
    for p_seq, p_ens in zip(trained["sequential"][0], trained["ensemble"][0]):
        for a, b in zip(p_seq.parameters(), p_ens.parameters()):
            torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(
        trained["sequential"][1], trained["ensemble"][1], rtol=1e-4, atol=1e-6
    )
