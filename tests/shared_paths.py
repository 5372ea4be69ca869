"""Where the workplace's shared folder lies: ``shared/`` beside the checkout or beside one of
its parents (CI: ``../shared``; a git worktree one level deeper finds the same folder).

``DEMOSIFT_SHARED`` overrides it.
"""

import os
from pathlib import Path


def _find_shared() -> Path:
    if "DEMOSIFT_SHARED" in os.environ:
        return Path(os.environ["DEMOSIFT_SHARED"])
    checkout = Path(__file__).resolve().parents[1]
    for parent in checkout.parents:
        if (parent / "shared" / "fixtures").is_dir():
            return parent / "shared"
    return checkout.parent / "shared"  # absent: the tests that need it say where they looked


SHARED = _find_shared()
LEROBOT_FIXTURES = SHARED / "fixtures" / "lerobot"
LEROBOT_VENV_BUILDER = SHARED / "checks" / "lerobot-venv"
