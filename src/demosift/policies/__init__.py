"""Behaviour cloning: policies, the training loop and cross-validated prediction."""
