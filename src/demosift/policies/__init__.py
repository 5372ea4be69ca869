"""Behaviour cloning: policies, the training loop and cross-validated prediction.

Public API::

    MLPPolicy(state_dim, action_dim, action_low, action_high, hidden_sizes=(64, 64), seed=0)
    ConvPolicy(image_size=64, action_dim=2, action_low, action_high, conv_channels=8, ...)
    build_policy("mlp" | "conv" | "auto", demos, **kwargs) -> Policy
    train(policy, demos, *, iterations, batch_size, lr, seed, progress=None) -> TrainResult
    policy.act(observation) -> (d,) action;  policy.predict(frames or demos) -> N x d
    evaluate(policy, env, initial_states, *, seed=0) -> EvaluationResult
    cross_val_predict(demos, make_policy, *, n_folds=11, seed=0, train_kwargs=None,
                      groups=None, holdout_test_fold=True, training="auto",
                      backend="local" | "ray" | Backend, n_jobs=1, device="cpu",
                      progress=None) -> CrossValPrediction
    save_policy(policy, path) / load_policy(path)

Training defaults live in :class:`TrainConfig`.
"""

from demosift.policies.base import Policy
from demosift.policies.config import TrainConfig
from demosift.policies.conv import ConvPolicy
from demosift.policies.crossval import CrossValPrediction, assign_folds, cross_val_predict
from demosift.policies.evaluation import EvaluationResult, evaluate
from demosift.policies.factory import POLICY_KINDS, build_policy, policy_class
from demosift.policies.io import load_policy, read_policy_file, save_policy
from demosift.policies.mlp import MLPPolicy
from demosift.policies.training import TrainResult, batch_schedule, fit_policies, train

__all__ = [
    "POLICY_KINDS",
    "ConvPolicy",
    "CrossValPrediction",
    "EvaluationResult",
    "MLPPolicy",
    "Policy",
    "TrainConfig",
    "TrainResult",
    "assign_folds",
    "batch_schedule",
    "build_policy",
    "cross_val_predict",
    "evaluate",
    "fit_policies",
    "load_policy",
    "policy_class",
    "read_policy_file",
    "save_policy",
    "train",
]
