"""Shared fixtures: the real frames in tests/data (licences: tests/data/README.md)."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
TEST_DATA = REPO / "tests" / "data"
# the datasets the tests read, each a folder of the camrot_data directory
DATASETS = ("kitti", "mmdet3d_kitti", "nuscenes_demo", "nyu", "omni3d_sunrgbd", "sunrgbd_raw")


def data_dir() -> Path:
    """tests/data, or the folder named by CAMROT_TEST_DATA (same layout) when it is set."""
    env = os.environ.get("CAMROT_TEST_DATA")
    return Path(env) if env else TEST_DATA


def missing_datasets(d: Path) -> list[str]:
    """The DATASETS folders that `d` lacks."""
    return [name for name in DATASETS if not (d / name).is_dir()]


@pytest.fixture(scope="session")
def camrot_data() -> Path:
    """The real-frame directory: kitti/, mmdet3d_kitti/, nuscenes_demo/, nyu/, omni3d_sunrgbd/, sunrgbd_raw/.

    Missing data is an error, never a skip: the frames ship with the repository.
    """
    d = data_dir()
    missing = missing_datasets(d)
    if missing:
        raise FileNotFoundError(f"test data folder {d} lacks {missing} (the repository ships them in tests/data; "
                                "CAMROT_TEST_DATA, if set, must name a folder with the same layout)")
    return d
