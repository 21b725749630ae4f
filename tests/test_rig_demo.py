"""`camrot demo --rig`: the README's multi-camera figure is made from the real sample."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from camrot.cli import main

DATA = Path(__file__).parent / "data" / "nuscenes_demo"


def test_demo_rig_writes_the_figure(tmp_path, capsys):
    assert main(["demo", "--rig", str(DATA), "--out", str(tmp_path)]) == 0
    img = cv2.cvtColor(cv2.imread(str(tmp_path / "rig.png")), cv2.COLOR_BGR2RGB)
    h = img.shape[0]
    # pure box colours are drawn in both halves (original and turned views); LiDAR points colour both
    green = (img[..., 0] < 30) & (img[..., 1] > 225) & (img[..., 2] < 30)
    assert green[: h // 2].sum() > 50 and green[h // 2:].sum() > 50
    assert "rig.png" in capsys.readouterr().out


def test_demo_rig_bad_dir(tmp_path, capsys):
    assert main(["demo", "--rig", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "camrot demo --rig" in capsys.readouterr().err
