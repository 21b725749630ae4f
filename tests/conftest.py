"""Shared fixtures: the real frames in ../shared/data."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def shared_data_dir() -> Path:
    env = os.environ.get("CAMROT_SHARED_DATA")
    return Path(env) if env else REPO.parent / "shared" / "data"


@pytest.fixture(scope="session")
def camrot_data() -> Path:
    d = shared_data_dir()
    if not d.is_dir():
        raise FileNotFoundError(f"shared data not found at {d}; set CAMROT_SHARED_DATA")
    return d
