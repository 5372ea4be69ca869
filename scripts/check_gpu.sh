#!/usr/bin/env bash
# The GPU path (--device cuda) checked in one call, under 5 minutes, on a machine with a CUDA GPU.
#
#   bash scripts/check_gpu.sh                 # on the GPU machine, from the repository root
#   bash scripts/check_gpu.sh --fetch-wheels  # beforehand, on a machine with network access
#
# 1. the gpu-marked tests (tests/policies/test_policy_gpu.py: CPU vs CUDA held-out predictions
#    within 1e-3 and per-frame error ranks within Spearman 0.999 after 40 steps, MLP and conv,
#    sequential and ensemble; the CLI's `score --device cuda`), which skip without a GPU;
# 2. scripts/check_gpu.py: the CPU-vs-CUDA table (time, ratio, max prediction difference,
#    Spearman) and the 11 conv fold models at paper scale on the GPU, sequential vs ensemble.
#
# Uses the machine's python3 and its CUDA torch (never installs torch). demosift's pure-Python
# dependencies that such an image may lack (gymnasium and its Farama-Notifications) travel as
# wheels in .whl/ (git-ignored: carry it): --fetch-wheels downloads them here.
# Output: a log in ${OUT:-.}/check_gpu.log.
set -uo pipefail
cd "$(dirname "$0")/.."

if [[ "${1:-}" == "--fetch-wheels" ]]; then
    exclude="$(git rev-parse --git-path info/exclude)"
    grep -qx '/.whl/' "$exclude" 2>/dev/null || echo '/.whl/' >> "$exclude"
    "${PYTHON:-python3}" -m pip download --no-deps --only-binary=:all: --python-version 3.12 \
        --implementation cp --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 \
        -d .whl "gymnasium==1.4.0" "farama-notifications==0.0.6"
    exit $?
fi

PY="${PYTHON:-python3}"
LOG="${OUT:-.}/check_gpu.log"
if ! "$PY" -c "import gymnasium" 2>/dev/null; then
    if compgen -G ".whl/*.whl" >/dev/null; then
        "$PY" -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
            --target /tmp/demosift-site .whl/*.whl || exit 2
        export PYTHONPATH="/tmp/demosift-site${PYTHONPATH:+:$PYTHONPATH}"
    else
        echo "gymnasium is missing: run 'bash scripts/check_gpu.sh --fetch-wheels' where pip" \
             "reaches PyPI and carry .whl/" >&2
        exit 2
    fi
fi
export PYTHONPATH="$PWD/src${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
"$PY" -c "import sys, torch; sys.exit(0 if torch.cuda.is_available() else 'torch sees no CUDA GPU here')" || exit 2
{
    echo "== gpu tests"
    timeout 150 "$PY" -m pytest -q -p no:cacheprovider -m gpu -rs tests/policies/test_policy_gpu.py
    tests=$?
    echo "== CPU vs CUDA"
    timeout 150 "$PY" scripts/check_gpu.py
    table=$?
    echo "== gpu tests exit $tests, table exit $table"
    exit $((tests != 0 || table != 0))
} 2>&1 | tee "$LOG"
exit "${PIPESTATUS[0]}"
