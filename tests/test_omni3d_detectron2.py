"""The optional detectron2 wrapper: importable without detectron2, usable with it."""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest

import camrot
import camrot.adapters.detectron2 as d2a

HAS_D2 = importlib.util.find_spec("detectron2") is not None


@pytest.mark.skipif(HAS_D2, reason="detectron2 is installed")
def test_without_detectron2_the_module_imports_and_explains():
    assert d2a.AVAILABLE is False
    with pytest.raises(ImportError, match="detectron2"):
        d2a.CamRotTransform  # noqa: B018
    with pytest.raises(ImportError, match="detectron2"):
        d2a.transform_annotations([], [])


@pytest.mark.skipif(not HAS_D2, reason="detectron2 not installed (not on PyPI)")
def test_with_detectron2(camrot_data):
    from camrot.adapters.omni3d import transform_record
    from camrot.io.omni3d import image_camera, read_omni3d

    rec = next(read_omni3d(camrot_data / "omni3d_sunrgbd" / "omni3d_sunrgbd.json").records())
    img = np.zeros((rec["height"], rec["width"], 3), np.uint8)
    aug = d2a.CamRotAugmentation(camrot.presets.omni3d_sunrgbd(p=1.0, seed=0))
    inp = d2a.CamRotAugInput(img, rec["K"])
    tl = aug(inp)
    t = tl if isinstance(tl, d2a.CamRotTransform) else tl.transforms[0]
    assert inp.image.shape[:2] == t.camrot.dst.shape and np.allclose(inp.K, t.camrot.dst.K)
    anns = d2a.transform_annotations([t], rec["annotations"])
    ref = transform_record(rec, None, t.camrot).record["annotations"]
    assert anns == ref
    c = np.array([[10.0, 20.0]])
    assert np.allclose(t.inverse().apply_coords(t.apply_coords(c)), c)
    assert image_camera(rec).size == (rec["width"], rec["height"])
