"""The coherence episode rule: ``incoherent_episodes`` and ``clean --auto --coherent-episodes``."""

import numpy as np
import pytest

from demosift.clean.base import IssueReport
from demosift.clean.episodes import incoherent_episodes
from demosift.data import load
from demosift.data.demonstrations import Demonstrations
from demosift.data.validation import DatasetWarning
from demosift.errors import ConfigError

PLANTED = (3, 10, 17)


def _paths(n_episodes=24, length=25, planted=PLANTED, seed=0):
    """Three operators follow one path with noise; each planted episode heads elsewhere."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, length)
    states, actions = [], []
    for i in range(n_episodes):
        path = np.stack([t, t**2, np.zeros_like(t), np.sin(3 * t)], axis=1)
        if i in planted:  # a misread goal: another direction from start to end
            path[:, 2] = 1.5 * (t + 0.3) * (-1) ** i
        states.append(path + rng.normal(0, 0.05, path.shape))
        step = np.diff(path[:, 1:3], axis=0, append=path[-1:, 1:3])
        actions.append(np.tanh(step * 20) + rng.normal(0, 0.02, (length, 2)))
    return Demonstrations(
        actions=np.concatenate(actions).astype(np.float32),
        episode_ends=np.cumsum([length] * n_episodes),
        observations={"state": np.concatenate(states).astype(np.float32)},
        episode_meta=[{"operator": f"op{i % 3}"} for i in range(n_episodes)],
    )


@pytest.mark.parametrize("group_by", ["operator", None])
def test_the_coherence_rule_drops_the_episodes_that_did_something_else(group_by):
    drop, report = incoherent_episodes(_paths(), group_by=group_by)
    assert set(np.flatnonzero(drop)) == set(PLANTED)
    p = report.arrays["null_p_value"]  # the score other steps read, one per episode
    assert p.shape == (24,) and p[list(PLANTED)].max() < np.delete(p, PLANTED).min()


def test_the_coherence_rule_rarely_drops_from_a_dataset_where_everybody_did_the_same():
    # family-wise 5% per group: 10 datasets of 3 groups should lose about 1.5 episodes in all
    lost = [
        int(incoherent_episodes(_paths(planted=(), seed=s), group_by="operator")[0].sum())
        for s in range(10)
    ]
    assert sum(lost) <= 3 and max(lost) <= 1


def test_clean_auto_coherent_episodes_drops_them_and_records_which(tmp_path, capsys, run_cli):
    path = _paths().save(tmp_path / "paths.npz")
    args = ["clean", path, "--auto", "--folds", "3", "--iterations", "40", "--rounds", "1"]
    assert run_cli([*args, "-o", tmp_path / "plain.npz", "--save-scores", tmp_path / "p.h5"]) == 0
    coherent = ["-o", tmp_path / "coh.npz", "--save-scores", tmp_path / "c.h5"]
    assert run_cli([*args, *coherent, "--coherent-episodes"]) == 0
    printed = capsys.readouterr().out
    assert "incoherent" in printed
    kept_sources = {int(i) // 25 for i in load(tmp_path / "coh.npz").frame_ids}
    assert kept_sources.isdisjoint(PLANTED)
    plain = IssueReport.load(tmp_path / "p.h5")
    report = IssueReport.load(tmp_path / "c.h5")
    assert report.info["coherent_episodes"] and not plain.info["coherent_episodes"]
    by = report.info["rounds"][0]["episodes_dropped_by"]
    assert sorted(by["incoherent"]) == list(PLANTED)  # stable episode ids
    assert "incoherent" not in plain.info["rounds"][0]["episodes_dropped_by"]
    code = report.info["treatment_codes"]["episode_dropped"]
    planted_rows = np.concatenate([np.arange(25 * e, 25 * e + 25) for e in PLANTED])
    assert (report.arrays["treatment"][planted_rows] == code).all()


@pytest.mark.parametrize("rule", ["novel_episodes", "coherent_episodes"])
def test_an_episode_rule_without_a_state_observation_fails_before_any_training(rule, monkeypatch):
    from demosift.clean.auto import AutoClean
    from demosift.clean.confidence import LowConfidenceCorrection
    from demosift.errors import ConfigError

    demos = _paths()
    images = Demonstrations(
        actions=demos.actions,
        episode_ends=demos.episode_ends,
        observations={"image": np.zeros((demos.n_frames, 8, 8, 3), np.uint8)},
        episode_meta=demos.episode_meta,
    )

    def trained(*args, **kwargs):
        raise AssertionError("round 1 trained its fold models before the data was checked")

    monkeypatch.setattr(LowConfidenceCorrection, "score", trained)
    with pytest.raises(ConfigError, match=f"{rule} needs a 'state' observation"):
        AutoClean(n_folds=3, **{rule: True}).clean(images)


def test_score_method_coherence_refuses_the_training_options_it_would_ignore(
    tmp_path, capsys, run_cli
):
    path = _paths().save(tmp_path / "paths.npz")
    out = tmp_path / "coherence.h5"
    for given in (["--folds", "3"], ["--scorer-capacity", "auto"], ["--backend", "local"]):
        assert run_cli(["score", path, "-o", out, "--method", "coherence", *given]) == 2
        err = capsys.readouterr().err
        assert f"error: {given[0]} needs --method lcc" in " ".join(err.split()), err
        assert not out.exists()
    # the groups it compares within are its own option
    assert run_cli(["score", path, "-o", out, "--method", "coherence", "--group-by", "none"]) == 0
    report = IssueReport.load(out)
    assert report.info["group_by"] is None
    assert set(np.flatnonzero(report.is_issue)) == set(PLANTED)


def _line(err):
    return " ".join(err.split("(run with --debug")[0].split())


def test_score_method_coherence_refuses_a_group_by_key_no_episode_has(tmp_path, capsys, run_cli):
    path = _paths().save(tmp_path / "paths.npz")
    out = tmp_path / "coherence.h5"
    assert (
        run_cli(["score", path, "-o", out, "--method", "coherence", "--group-by", "operatr"]) == 2
    )
    line = _line(capsys.readouterr().err)
    assert line.startswith("error: --group-by 'operatr': no episode has"), line
    assert "keys: index, operator" in line and "--group-by none" in line, line
    assert "Did you mean 'operator'" in line and not out.exists()
    with pytest.raises(ConfigError, match="group_by='operatr'"):  # the library says so too
        incoherent_episodes(_paths(), group_by="operatr")
    # only some episodes have it: those without form one more group, and a warning says so
    demos = _paths()
    partial = Demonstrations(
        demos.actions, demos.episode_ends, demos.observations,
        episode_meta=[m if i % 2 else {} for i, m in enumerate(demos.episode_meta)],
    )  # fmt: skip
    with pytest.warns(DatasetWarning, match="12 of 24 episodes .* one more group"):
        _, report = incoherent_episodes(partial, group_by="operator")
    assert len(report.info["groups"]) == 4  # op0, op1, op2 and the episodes without one


def test_score_method_coherence_compares_the_observation_cbf_key_names(tmp_path, capsys, run_cli):
    demos = _paths()
    pose = Demonstrations(  # no 'state': the sensing observation has another name
        demos.actions, demos.episode_ends, {"pose": demos.observations["state"]},
        episode_meta=demos.episode_meta,
    )  # fmt: skip
    path = pose.save(tmp_path / "pose.npz")
    out = tmp_path / "coherence.h5"
    assert run_cli(["score", path, "-o", out, "--method", "coherence"]) == 2
    line = _line(capsys.readouterr().err)
    assert line.startswith("error: --cbf-key 'state': no such observation"), line
    assert "available: pose" in line and str(path) in line and not out.exists()
    assert run_cli(["score", path, "-o", out, "--method", "coherence", "--cbf-key", "pose"]) == 0
    capsys.readouterr()
    report = IssueReport.load(out)
    assert set(np.flatnonzero(report.is_issue)) == set(PLANTED)
    assert report.info["groups"][0]["sensing_features"][0].startswith("pose")
    # the low-confidence scores never read it
    assert run_cli(["score", path, "-o", out, "--cbf-key", "pose"]) == 2
    assert "--cbf-key needs --method coherence" in _line(capsys.readouterr().err)
