"""`demosift train` and `demosift evaluate` end to end on files."""

from __future__ import annotations

import json

import pytest

from demosift.cli import main
from demosift.data.synthetic import make_demos
from demosift.policies import ConvPolicy, MLPPolicy, load_policy


def run(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main(args)
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    state = make_demos(12, 25, state_dim=2, action_dim=1, seed=0).save(root / "state.npz")
    image = make_demos(8, 20, state_dim=2, image_size=16, seed=1).save(root / "image.npz")
    return state, image


def test_train_writes_a_loadable_policy_and_reports(tmp_path, datasets, capsys):
    state, image = datasets
    out = tmp_path / "mlp.pt"
    code, stdout, _ = run(
        ["train", str(state), "-o", str(out), "--policy", "mlp", "--iterations", "60",
         "--seed", "3", "--json", "-q"],
        capsys,
    )  # fmt: skip
    assert code == 0
    record = json.loads(stdout)
    assert record["train"]["iterations"] == 60 and record["train"]["seed"] == 3
    policy = load_policy(out)
    assert isinstance(policy, MLPPolicy)
    assert policy.metadata["dataset_fingerprint"] == record["dataset_fingerprint"]
    assert len(policy.metadata["loss_curve"]) == 60
    # auto picks the conv policy for image data; the table output names the error
    code, stdout, _ = run(
        ["train", str(image), "-o", str(tmp_path / "c.pt"), "--iterations", "5"], capsys
    )
    assert code == 0 and "training error" in stdout
    assert isinstance(load_policy(tmp_path / "c.pt"), ConvPolicy)


def test_train_refuses_to_overwrite_and_names_bad_choices(tmp_path, datasets, capsys):
    state, _ = datasets
    out = tmp_path / "p.pt"
    assert run(["train", str(state), "-o", str(out), "--iterations", "2", "-q"], capsys)[0] == 0
    code, _, err = run(["train", str(state), "-o", str(out), "--iterations", "2", "-q"], capsys)
    assert code == 2 and "--overwrite" in err
    code, _, err = run(
        ["train", str(state), "-o", str(out), "--policy", "cnn", "--overwrite"], capsys
    )
    assert code == 2 and "unknown policy 'cnn'" in err
    code, _, err = run(
        ["train", str(state), "-o", str(out), "--policy", "conv", "--overwrite"], capsys
    )
    assert code == 2 and "image" in err


def test_evaluate_in_a_gymnasium_env(tmp_path, datasets, capsys):
    state, _ = datasets
    policy = tmp_path / "mc.pt"
    run(["train", str(state), "-o", str(policy), "--iterations", "5", "-q"], capsys)
    results = tmp_path / "eval.json"
    code, stdout, _ = run(
        ["evaluate", str(policy), "--env", "MountainCarContinuous-v0", "--episodes", "2",
         "--max-steps", "10", "-o", str(results), "-q"],
        capsys,
    )  # fmt: skip
    assert code == 0 and "success rate" in stdout
    record = json.loads(results.read_text())
    assert record["n_episodes"] == 2 and record["lengths"] == [10, 10]
    code, _, err = run(["evaluate", str(policy), "--env", "MountainCarContinuos-v0"], capsys)
    assert code == 2 and "Did you mean 'MountainCarContinuous-v0'" in err


def test_evaluate_on_part_extraction(tmp_path, capsys):
    pytest.importorskip("demosift.sim.part_extraction")
    demos = make_demos(4, 10, state_dim=2, image_size=64, seed=2)
    data = demos.save(tmp_path / "pe.npz")
    policy = tmp_path / "pe.pt"
    run(["train", str(data), "-o", str(policy), "--iterations", "2", "-q"], capsys)
    code, stdout, _ = run(
        ["evaluate", str(policy), "--env", "demosift/PartExtraction-v0", "--episodes", "2",
         "--max-steps", "3", "--json", "-q"],
        capsys,
    )  # fmt: skip
    assert code == 0
    record = json.loads(stdout)
    assert record["initial_states"] == "2 of 30 'test' initial states"
    assert record["lengths"] == [3, 3]
    code, _, err = run(["evaluate", str(policy), "--episodes", "31", "-q"], capsys)
    assert code == 2 and "at most" in err
