"""``device="cuda"``: fold training and prediction on a GPU give the CPU's results (within float).

Marked ``gpu``; every test skips, with the reason, where torch sees no CUDA GPU (this project's
CI and its 2-core machine). ``scripts/check_gpu.sh`` runs them on a machine with one and
prints the CPU-vs-CUDA table with timings.

Tolerances: a GPU sums in another order (and cuDNN picks its own convolution algorithm), so a
trained model differs from the CPU's by rounding that training amplifies. TF32 is switched off
here so that the comparison is float32 against float32. After a short training (40 steps), the
held-out predictions agree within ``PRED_ATOL`` (actions lie in [-1, 1]) and the per-frame
scores' ranking within ``RANK_MIN`` Spearman correlation.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.stats import spearmanr

from demosift.data.synthetic import make_demos
from demosift.policies import cross_val_predict

pytestmark = [
    pytest.mark.gpu,
    pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA GPU: torch sees none"),
]

PRED_ATOL = 1e-3
RANK_MIN = 0.999
SHORT = {"iterations": 40, "batch_size": 32}


@pytest.fixture(autouse=True)
def _float32_on_the_gpu():
    matmul, cudnn = torch.backends.cuda.matmul.allow_tf32, torch.backends.cudnn.allow_tf32
    torch.backends.cuda.matmul.allow_tf32 = torch.backends.cudnn.allow_tf32 = False
    yield
    torch.backends.cuda.matmul.allow_tf32, torch.backends.cudnn.allow_tf32 = matmul, cudnn


def _agree(cpu, gpu) -> None:
    a, b = cpu.heldout_predictions, gpu.heldout_predictions
    held = ~np.isnan(a).any(axis=1)
    assert np.array_equal(held, ~np.isnan(b).any(axis=1))
    assert np.abs(a[held] - b[held]).max() < PRED_ATOL
    assert spearmanr(cpu.cv_error[held], gpu.cv_error[held]).statistic > RANK_MIN


@pytest.mark.parametrize("training", ["ensemble", "sequential"])
def test_mlp_folds_on_cuda_equal_cpu(training):
    demos = make_demos(24, (30, 40), n_operators=2, outlier_fraction=0.06, seed=3)
    kwargs = dict(n_folds=4, seed=0, groups="operator", train_kwargs=SHORT, training=training)
    _agree(
        cross_val_predict(demos, "mlp", **kwargs),
        cross_val_predict(demos, "mlp", device="cuda", **kwargs),
    )


@pytest.mark.parametrize("training", ["ensemble", "sequential"])
def test_conv_folds_on_cuda_equal_cpu(training):
    demos = make_demos(16, (20, 30), image_size=32, outlier_fraction=0.06, seed=4)
    kwargs = dict(n_folds=3, seed=1, train_kwargs=SHORT, training=training)
    _agree(
        cross_val_predict(demos, "conv", **kwargs),
        cross_val_predict(demos, "conv", device="cuda", **kwargs),
    )


def test_conv_ensemble_on_cuda_equals_sequential_on_cuda():
    demos = make_demos(16, (20, 30), image_size=32, seed=5)
    kwargs = dict(n_folds=3, seed=2, train_kwargs=SHORT, device="cuda")
    ens = cross_val_predict(demos, "conv", training="ensemble", **kwargs)
    seq = cross_val_predict(demos, "conv", training="sequential", **kwargs)
    _agree(seq, ens)


def test_cli_score_on_cuda_matches_cpu(tmp_path):
    from demosift.clean.base import IssueReport
    from demosift.cli import main

    path = make_demos(16, (20, 30), n_operators=2, outlier_fraction=0.06, seed=6).save(
        tmp_path / "d.h5"
    )
    reports = {}
    for device in ("cpu", "cuda"):
        out = tmp_path / f"{device}.h5"
        argv = ["score", str(path), "-o", str(out), "--folds", "3", "--device", device]
        try:
            main([*argv, "--iterations", "40"])
        except SystemExit as exc:
            assert exc.code in (0, None)
        reports[device] = IssueReport.load(out)
    assert np.array_equal(reports["cpu"].ids, reports["cuda"].ids)
    held = ~np.isnan(reports["cpu"].scores)
    assert spearmanr(reports["cpu"].scores[held], reports["cuda"].scores[held]).statistic > RANK_MIN
