"""`camrot check` passes on the real KITTI / Omni3D / NYU frames and fails, with a clear message,
on deliberately corrupted copies (a wrong cx, P2 swapped with P3, a broken R_cam, wrong depth units)."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from camrot.cli import main
from camrot.io import kitti


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    for p in dst.rglob("*"):
        p.chmod(0o755 if p.is_dir() else 0o644)
    return dst


@pytest.mark.parametrize("name,fmt", [("kitti", "kitti"), ("omni3d_sunrgbd", "omni3d"), ("nyu", "nyu")])
def test_check_passes_on_real_data(camrot_data: Path, name: str, fmt: str, capsys) -> None:
    rc = main(["check", str(camrot_data / name), "--json", "--transforms", "6"])
    out = capsys.readouterr().out
    r = json.loads(out)
    assert rc == 0, r["problems"]
    assert r["passed"] and r["format"] == fmt and r["transforms"] == 6 * r["samples"]
    by = {c["name"]: c for c in r["checks"]}
    assert by["reprojection of 3D points vs H"]["stats"]["max"] < 1e-6
    assert by["depth: warped, lifted and rotated back"]["stats"]["max"] < 1e-5
    if fmt != "nyu":
        assert by["reprojection of box corners vs H"]["stats"]["max"] < 1e-6
        assert by["cuboid pose vs moved corners"]["stats"]["max"] < 1e-9
        assert by["annotated 2D boxes vs projected 3D boxes"]["stats"]["median"] > 0.85
    assert r["canvas"]["share_left"] == 0.0  # the expand canvas keeps every object


def test_check_table_and_format_flag(camrot_data: Path, capsys) -> None:
    assert main(["check", str(camrot_data / "kitti" / "training"), "--format", "kitti", "-n", "1"]) == 0
    out = capsys.readouterr().out
    assert "PASS" in out and "reprojection of 3D points vs H" in out and "canvas growth" in out


def test_check_same_canvas_reports_objects_leaving(camrot_data: Path, capsys) -> None:
    rc = main(["check", str(camrot_data / "omni3d_sunrgbd"), "--canvas", "same", "--yaw", "40", "--json",
               "--transforms", "8"])
    r = json.loads(capsys.readouterr().out)
    assert rc == 0 and r["canvas"]["objects_left"] > 0


def _rewrite_calib(root: Path, fn) -> None:
    for p in sorted((root / "training" / "calib").glob("*.txt")):
        c = kitti.read_calib(p)
        fn(c)
        p.write_text(kitti.format_calib(c))


def test_check_fails_on_swapped_p2(camrot_data: Path, tmp_path: Path, capsys) -> None:
    d = _copy(camrot_data / "kitti", tmp_path / "kitti")

    def swap(c):
        c["P2"], c["P3"] = c["P3"], c["P2"]
    _rewrite_calib(d, swap)
    assert main(["check", str(d)]) == 1
    cap = capsys.readouterr()
    assert "FAIL" in cap.out and "P2" in cap.err and "annotated 2D boxes" in cap.err or "2D boxes" in cap.err


def test_check_fails_on_wrong_cx(camrot_data: Path, tmp_path: Path, capsys) -> None:
    d = _copy(camrot_data / "kitti", tmp_path / "kitti")

    def shift_cx(c):  # P2 = K [I | t]: move cx by 40 px, keep t
        c["P2"][0, 2] += 40
        c["P2"][0, 3] += 40 * c["P2"][2, 3]
    _rewrite_calib(d, shift_cx)
    assert main(["check", str(d), "--json"]) == 1
    r = json.loads(capsys.readouterr().out)
    codes = {p["code"] for p in r["problems"] if p["severity"] == "ERROR"}
    assert "label_projection" in codes
    msg = next(p["message"] for p in r["problems"] if p["code"] == "label_projection")
    assert "cx" in msg and "px" in msg


def _omni3d_copy(camrot_data: Path, tmp_path: Path, edit) -> Path:
    d = _copy(camrot_data / "omni3d_sunrgbd", tmp_path / "o3d")
    j = d / "omni3d_sunrgbd.json"
    data = json.loads(j.read_text())
    edit(data)
    j.write_text(json.dumps(data))
    return d


def test_check_fails_on_bad_rcam_and_wrong_cx_omni3d(camrot_data: Path, tmp_path: Path, capsys) -> None:
    def skew_R(data):
        R = np.array(data["annotations"][0]["R_cam"])
        data["annotations"][0]["R_cam"] = (R * np.array([1.0, 1.1, 1.0])).tolist()
    assert main(["check", str(_omni3d_copy(camrot_data, tmp_path / "a", skew_R))]) == 1
    assert "r_not_orthonormal" in capsys.readouterr().out

    def shift_cx(data):
        data["images"][0]["K"][0][2] += 60.0
    assert main(["check", str(_omni3d_copy(camrot_data, tmp_path / "b", shift_cx))]) == 1
    out = capsys.readouterr().out
    assert "label_projection" in out and "cx_off_centre" in out


def test_check_fails_on_depth_units(camrot_data: Path, tmp_path: Path, capsys) -> None:
    d = _copy(camrot_data / "nyu", tmp_path / "nyu")
    j = d / "nyu_annotations.json"
    data = json.loads(j.read_text())
    for f in data["files"]:
        f["depth_scale"] = 1.0  # millimetres read as metres
    j.write_text(json.dumps(data))
    assert main(["check", str(d)]) == 1
    assert "depth_units" in capsys.readouterr().out


def test_check_bad_path(tmp_path: Path, capsys) -> None:
    assert main(["check", str(tmp_path)]) == 2
    assert "--format" in capsys.readouterr().err
