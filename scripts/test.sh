#!/usr/bin/env bash
# The README's test command: set up (with test tools), lint, run the default (fast) test suite.
# Slow experiments are excluded by default; run them with: .venv/bin/pytest -m slow
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --test
.venv/bin/ruff check .
.venv/bin/python -m pytest -q "$@"
