#!/usr/bin/env bash
# Load every kind of dataset demosift writes with the real lerobot 0.4.4 and print a table.
# Usage: scripts/check_lerobot.sh [WORK_DIR]   (default: a temporary directory)
#   builds (once) the venv of ../shared/checks/lerobot-venv, then:
#   1. lerobot converts the image fixture to video (a video dataset lerobot itself wrote);
#   2. demosift writes simulated, split, masked, NaN, jitter-corrected, idle-trimmed and video
#      datasets (check_lerobot_make.py), each with the arrays lerobot must give back;
#   3. lerobot loads each one and runs delete_episodes, split_dataset, merge_datasets,
#      convert_image_to_video_dataset and modify_tasks on it (check_lerobot_verify.py);
#   4. demosift reads lerobot's edited datasets back (check_lerobot_make.py --readback).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
repo=$(dirname "$here")
work=${1:-$(mktemp -d /tmp/demosift-lerobot-check.XXXXXX)}
mkdir -p "$work"
demosift_py=${DEMOSIFT_PYTHON:-$repo/.venv/bin/python}
# shared/ beside the checkout or beside one of its parents (a git worktree lies one level deeper)
shared=${DEMOSIFT_SHARED:-}
if [[ -z $shared ]]; then
  dir=$repo
  while [[ $dir != / ]]; do
    dir=$(dirname "$dir")
    if [[ -d $dir/shared/checks ]]; then shared=$dir/shared; break; fi
  done
fi
if [[ ! -x $shared/checks/lerobot-venv ]]; then
  echo "error: $shared/checks/lerobot-venv not found; set DEMOSIFT_SHARED to the shared folder" >&2
  exit 2
fi
export DEMOSIFT_SHARED=$shared
lerobot_py=$("$shared/checks/lerobot-venv" 2>/dev/null | tail -1)
export HF_HUB_OFFLINE=1 SVT_LOG=1 HF_DATASETS_CACHE="$work/.hf-cache"
"$lerobot_py" "$here/check_lerobot_verify.py" convert "$work" \
  "$shared/fixtures/lerobot/images_parquet" >/dev/null 2>"$work/convert.log"
PYTHONPATH="$repo/src" "$demosift_py" "$here/check_lerobot_make.py" "$work" "$work/lerobot_video"
"$lerobot_py" "$here/check_lerobot_verify.py" verify "$work" 2>"$work/verify.log"
PYTHONPATH="$repo/src" "$demosift_py" "$here/check_lerobot_make.py" --readback "$work"
