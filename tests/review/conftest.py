"""Fixtures of the review app's tests."""

from __future__ import annotations

from pathlib import Path

import pytest
from review_data import Scored, make_scored


@pytest.fixture
def scored(tmp_path: Path) -> Scored:
    return make_scored(tmp_path)
