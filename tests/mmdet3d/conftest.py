"""tests/mmdet3d: the MMDetection3D 1.4 adapter, run in its own env by `nox -s mmdet3d`.

Without mmdet3d these files are not collected (the core env has numpy 2 and no mmdet3d),
unless CAMROT_REQUIRE_MMDET3D=1 (set by the nox session): then a missing stack is an error.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

try:
    import mmdet3d  # noqa: F401
    import mmcv.ops  # noqa: F401  (full mmcv with CPU ops)
    _IMPORT_ERROR = None
except Exception as e:  # pragma: no cover - depends on the env
    _IMPORT_ERROR = e

if _IMPORT_ERROR is not None:
    if os.environ.get("CAMROT_REQUIRE_MMDET3D") == "1":
        raise RuntimeError(f"CAMROT_REQUIRE_MMDET3D=1 but the mmdet3d stack does not import: {_IMPORT_ERROR!r}")
    collect_ignore_glob = ["test_*.py"]
else:
    from mmdet3d.utils import register_all_modules

    register_all_modules(init_default_scope=True)
    import camrot.adapters.mmdet3d  # noqa: F401  (registers CameraRotation3D / CameraMirror3D)

REPO = Path(__file__).resolve().parents[2]
CLASSES = ["Pedestrian", "Cyclist", "Car"]


@pytest.fixture(scope="session")
def kitti_root(camrot_data: Path) -> Path:
    """Real KITTI object frames (000000, 000001) with calib/label/image/velodyne."""
    return camrot_data / "kitti"


@pytest.fixture(scope="session")
def kitti_pkl(kitti_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Our converter's mmdet3d 1.x info pkl for the real KITTI frames."""
    from camrot.io.kitti_mmdet3d import convert

    out = tmp_path_factory.mktemp("kitti_infos") / "kitti_infos_train.pkl"
    convert(kitti_root / "training", out)
    return out


@pytest.fixture(scope="session")
def mmdet3d_fixture_root(camrot_data: Path) -> Path:
    """MMDetection3D's own KITTI test fixture (1 frame, mmdet3d 1.x infos)."""
    return camrot_data / "mmdet3d_kitti"


_REPORT: dict = {}


@pytest.fixture(autouse=True)
def _seed_global_rngs():
    """mmdet3d's transforms draw from numpy's global RNG: seed it so every test is deterministic."""
    import numpy as np

    np.random.seed(0)
    yield


@pytest.fixture(scope="session")
def consistency_report() -> dict:
    """Numbers the tests measured (printed at the end of the run, and written to $CAMROT_REPORT if set)."""
    return _REPORT


def pytest_terminal_summary(terminalreporter, exitstatus, config):  # pragma: no cover - reporting
    if not _REPORT:
        return
    import json

    terminalreporter.section("camrot mmdet3d consistency")
    for k, v in _REPORT.items():
        terminalreporter.write_line(f"{k}: {json.dumps(v)}")
    path = os.environ.get("CAMROT_REPORT")
    if path:
        Path(path).write_text(json.dumps(_REPORT, indent=1))
