#!/usr/bin/env bash
# Create .venv and install demosift into it. With --test, also the test tools and Debian's
# chromium (for the review app's browser tests). Safe to run again: it only adds what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
want_test=0
[[ ${1:-} == --test ]] && want_test=1
if [[ ! -x .venv/bin/python ]]; then
  python3 -m venv .venv
fi
. .venv/bin/activate
python -m pip install -q --upgrade pip
# torch first, pinned: the CPU build lies on this machine's disk; an unpinned range would pull
# a multi-GB CUDA build. pyproject.toml declares a range that 2.13.0 satisfies.
python -m pip install -q "torch==2.13.0"
if ((want_test)); then
  # fetch: gymnasium-robotics + mujoco<3.4 for the second task (demosift/FetchPush-v0)
  # the tests use every optional part: video (PyAV), the FetchPush task, a real Ray cluster
  python -m pip install -q -e ".[test,video,fetch,ray]"
  if ! command -v chromium >/dev/null 2>&1 || ! command -v chromedriver >/dev/null 2>&1; then
    if command -v apt-get >/dev/null 2>&1; then
      SUDO=""; [[ $(id -u) -ne 0 ]] && SUDO="sudo"
      $SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium chromium-driver >/dev/null
    else
      echo "setup: chromium not found and apt-get unavailable; browser tests will be skipped" >&2
    fi
  fi
else
  python -m pip install -q -e .
fi
