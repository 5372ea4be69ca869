"""Every kind of dataset demosift writes, loaded and edited by the real lerobot 0.4.4 (slow).

Runs ``scripts/check_lerobot.sh``: it builds (once) the venv of
``../shared/checks/lerobot-venv``, has lerobot convert its image fixture to video, writes
demosift's datasets and checks each with lerobot's ``LeRobotDataset`` (values, timestamps,
episode bounds, ``delta_timestamps`` windows across gaps, DataLoader), ``delete_episodes``,
``convert_image_to_video_dataset`` and ``modify_tasks``, then reads lerobot's results back.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from tests.shared_paths import LEROBOT_VENV_BUILDER, SHARED

ROOT = Path(__file__).resolve().parents[2]
BUILDER = LEROBOT_VENV_BUILDER


@pytest.mark.slow
def test_real_lerobot_reads_what_demosift_writes(tmp_path):
    if not BUILDER.exists():
        pytest.skip("the lerobot venv builder is not on this machine")
    env = {**os.environ, "DEMOSIFT_PYTHON": sys.executable, "DEMOSIFT_SHARED": str(SHARED)}
    result = subprocess.run(
        [str(ROOT / "scripts/check_lerobot.sh"), str(tmp_path)],
        capture_output=True,
        text=True,
        env=env,
        timeout=1800,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert json.loads((tmp_path / "failed.json").read_text()) == [], result.stdout[-4000:]
    rows = {r["dataset"]: r for r in json.loads((tmp_path / "results.json").read_text())}
    assert {"removed_split", "video_copied", "video_split", "nan_annotations"} <= set(rows)
    assert rows["video_copied"]["image_error"] == 0.0  # copied packets: lerobot's pixels exactly
    assert rows["video_copied"]["mp4_bytes_vs_source"] < 1.5
    assert rows["removed_joined"]["windows_across_gaps"] > 0  # the check can fail
    assert all(r["windows_across_gaps"] == 0 for n, r in rows.items() if n != "removed_joined")
