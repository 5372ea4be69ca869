"""Remy2009Config.nets_config: the one build of the per-axis networks' settings."""

import dataclasses

from demosift.experiments.remy2009 import Remy2009Config
from demosift.experiments.remy2009_nets import AxisNetsConfig


def test_nets_config_carries_every_setting_the_experiment_declares():
    cfg = Remy2009Config(n_hidden=7, epochs=11, n_restarts=3, combine="best", select_by="heldout")
    nets = cfg.nets_config(seed=12)
    assert isinstance(nets, AxisNetsConfig) and nets.seed == 12
    shared = {f.name for f in dataclasses.fields(AxisNetsConfig)} & set(cfg.to_dict())
    assert {"n_hidden", "epochs", "n_restarts", "combine", "select_by", "tolerances"} <= shared
    for name in shared:
        assert getattr(nets, name) == getattr(cfg, name), name
