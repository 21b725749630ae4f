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


# -- no vacuous PASS, broken samples named, options checked up front -------------------------------------

def _kitti_copy(camrot_data: Path, tmp_path: Path) -> Path:
    return _copy(camrot_data / "kitti", tmp_path / "kitti")


def _json_report(capsys) -> dict:
    return json.loads(capsys.readouterr().out)


def test_empty_dataset_fails(tmp_path: Path, capsys) -> None:
    for d in ("image_2", "calib"):
        (tmp_path / "k" / "training" / d).mkdir(parents=True)
    assert main(["check", str(tmp_path / "k"), "--json"]) == 1
    r = _json_report(capsys)
    assert r["samples"] == 0 and not r["passed"] and "no_samples" in {p["code"] for p in r["problems"]}


@pytest.mark.parametrize("gone", [["000000"], ["000000", "000001"]])
def test_missing_images_are_reported(camrot_data: Path, tmp_path: Path, capsys, gone: list[str]) -> None:
    d = _kitti_copy(camrot_data, tmp_path)
    for g in gone:
        (d / "training" / "image_2" / f"{g}.png").unlink()
    assert main(["check", str(d), "--json"]) == 1
    r = _json_report(capsys)
    assert r["samples"] == 2 and not r["passed"]
    bad = {p["code"]: p for p in r["problems"]}["unreadable"]
    assert bad["samples"] == gone
    assert all(any(f"{g}.png" in f and "no such file" in f for f in r["failures"]) for g in gone)


def test_jpg_image_folder_is_checked(camrot_data: Path, tmp_path: Path, capsys) -> None:
    import cv2
    d = _kitti_copy(camrot_data, tmp_path)
    for p in sorted((d / "training" / "image_2").glob("*.png")):
        cv2.imwrite(str(p.with_suffix(".jpg")), cv2.imread(str(p)))
        p.unlink()
    assert main(["check", str(d), "--json"]) == 0
    r = _json_report(capsys)
    assert r["samples"] == 2 and r["passed"]


def test_nothing_to_check_fails(camrot_data: Path, tmp_path: Path, capsys) -> None:
    d = _kitti_copy(camrot_data, tmp_path)
    shutil.rmtree(d / "training" / "label_2")
    shutil.rmtree(d / "training" / "velodyne")
    assert main(["check", str(d)]) == 1
    assert "nothing_checked" in capsys.readouterr().out


@pytest.mark.parametrize("damage,words", [("garbage", "non-finite"), ("truncate", "multiple of 16")])
def test_bad_lidar_is_reported_per_sample(camrot_data: Path, tmp_path: Path, capsys, damage: str, words: str) -> None:
    d = _kitti_copy(camrot_data, tmp_path)
    velo = d / "training" / "velodyne" / "000001.bin"
    if damage == "garbage":  # same size, bytes that decode to NaN / inf floats
        velo.write_bytes(b"\xff" * velo.stat().st_size)
    else:
        with open(velo, "r+b") as f:
            f.truncate(1000002)
    assert main(["check", str(d), "--json"]) == 1            # a dataset problem (1), not bad arguments (2)
    r = _json_report(capsys)
    assert {p["code"]: p for p in r["problems"]}["unreadable"]["samples"] == ["000001"]
    assert any(f.startswith("000001:") and "000001.bin" in f and words in f for f in r["failures"]), r["failures"]


def test_worst_sample_fails_and_is_named(camrot_data: Path, tmp_path: Path, capsys) -> None:
    """One frame's labels 1.5 m off: the median over all objects hides it, the per-sample verdict does not."""
    d = _kitti_copy(camrot_data, tmp_path)
    lab = d / "training" / "label_2" / "000000.txt"
    objs = kitti.read_labels(lab)
    for o in objs:
        if o.type != "DontCare":
            o.location = o.location + np.array([1.5, 0.0, 0.0])
    lab.write_text(kitti.format_labels(objs))
    assert main(["check", str(d), "--json"]) == 1
    r = _json_report(capsys)
    by = {c["name"]: c for c in r["checks"]}["annotated 2D boxes vs projected 3D boxes"]
    assert by["stats"]["median"] > 0.75                      # the pooled median alone would pass
    assert by["status"] == "FAIL" and by["stats"]["worst_sample"] == "000000"
    assert {p["code"]: p for p in r["problems"]}["label_projection"]["samples"] == ["000000"]
    main(["check", str(d)])
    assert "worst samples, annotated 2D boxes vs projected 3D boxes: 000000" in capsys.readouterr().out


@pytest.mark.parametrize("opts,word", [(("-n", "-5"), "--samples"), (("--transforms", "0"), "--transforms"),
                                       (("--max-canvas", "-1"), "--max-canvas"), (("--mirror", "2"), "--mirror"),
                                       (("--tol-px", "nan"), "--tol-px"), (("--json", "nodir/r.json"), "does not exist")])
def test_options_are_validated_up_front(camrot_data: Path, capsys, monkeypatch, tmp_path: Path, opts, word) -> None:
    monkeypatch.chdir(tmp_path)
    calls = []
    import camrot.cli.check as chk
    monkeypatch.setattr(chk, "open_dataset", lambda *a, **k: calls.append(a))   # must not be reached
    assert main(["check", str(camrot_data / "nyu"), *opts]) == 2
    assert word in capsys.readouterr().err and not calls


def test_file_where_a_dataset_is_expected(camrot_data: Path, capsys) -> None:
    img = camrot_data / "nyu" / "rgb" / "rgb_00000.jpg"
    assert main(["check", str(img)]) == 2
    err = capsys.readouterr().err
    assert "is a file" in err and "codec" not in err
    assert main(["check", str(img), "--format", "nyu"]) == 2
    err = capsys.readouterr().err
    assert "not a JSON file" in err and "Traceback" not in err


def test_closed_pipe_is_quiet(camrot_data: Path) -> None:
    """`camrot check ... | head`: the reader leaves early; no BrokenPipe traceback."""
    import os
    import subprocess
    import sys
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1] / "src"))
    proc = subprocess.Popen([sys.executable, "-m", "camrot", "check", str(camrot_data / "nyu"), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    proc.stdout.close()                                      # nobody reads: every write gets EPIPE
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert proc.returncode == 141 and "Traceback" not in err and "BrokenPipe" not in err, err


def test_progress_bar(camrot_data: Path, capsys) -> None:
    assert main(["check", str(camrot_data / "kitti"), "--transforms", "1", "--progress"]) == 0
    err = capsys.readouterr().err
    assert "check" in err and "2/2" in err
    assert main(["check", str(camrot_data / "kitti"), "--transforms", "1"]) == 0   # not a terminal: no bar
    assert "2/2" not in capsys.readouterr().err


def test_bound_hit_asks_the_geometry() -> None:
    """The clamp count comes from geometry.canvas (no second transform); oracle: the unclamped transform's size."""
    import camrot
    from camrot.cli.check import bound_hit
    from camrot.policy import RandomCameraRotation

    cam = camrot.Camera.from_fxfycxcy(500.0, 500.0, 300.0, 230.0, 640, 480)
    hits = 0
    for yaw, pitch, roll in [(0, 0, 0), (10, 5, 5), (35, 0, 0), (40, 30, 10), (0, 50, 0)]:
        p = RandomCameraRotation.Params(True, yaw, pitch, roll, False)
        for bound in (1.0, 1.2, 1.5, 3.0):
            big = camrot.rotation(cam, yaw, pitch, roll, max_canvas=1e6).dst
            clamped = camrot.rotation(cam, yaw, pitch, roll, max_canvas=bound, on_overflow="clamp").dst
            expect = (clamped.width, clamped.height) != (big.width, big.height)
            assert bound_hit(cam, p, bound) == expect, (yaw, pitch, roll, bound)
            hits += expect
    assert 0 < hits < 20
