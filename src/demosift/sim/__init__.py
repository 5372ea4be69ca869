"""Simulated tasks (gymnasium environments), scripted experts and simulated human operators."""
