"""Where the workplace's shared folder lies: beside the checkout (``../shared``), as in CI.

``DEMOSIFT_SHARED`` overrides it (a checkout elsewhere).
"""

import os
from pathlib import Path

SHARED = Path(os.environ.get("DEMOSIFT_SHARED", Path(__file__).resolve().parents[2] / "shared"))
LEROBOT_FIXTURES = SHARED / "fixtures" / "lerobot"
LEROBOT_VENV_BUILDER = SHARED / "checks" / "lerobot-venv"
