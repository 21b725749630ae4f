"""camrot.adapters.bev_registry: the drop-in steps, their registration and the configs/bev snippets."""
from __future__ import annotations

import importlib.util
import runpy
from pathlib import Path

import numpy as np
import pytest
from test_bev_layouts import (CAMERAS, _bevfusion_results, _check_floor, _lidar2cam, _post, bevdet_results,
                              colour_error, prepare_image_inputs)

from camrot.adapters import bev, bev_registry
from camrot.geometry.rig import intrinsics4
from camrot.io.nuscenes import load_sample

DATA = Path(__file__).parent / "data" / "nuscenes_demo"
CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "bev"


@pytest.fixture(scope="module")
def sample():
    return load_sample(DATA)


class _Registry:
    """The part of mmcv 1.x's Registry that registration uses (mmcv is not installed here)."""

    def __init__(self):
        self.modules = {}

    def register_module(self, module, force=False):
        if module.__name__ in self.modules and not force:
            raise KeyError(module.__name__)
        self.modules[module.__name__] = module


def test_registers_only_into_importable_registries():
    if importlib.util.find_spec("mmdet") is None:
        assert bev_registry.REGISTERED == []
    reg = _Registry()
    bev_registry.register(reg)
    assert set(reg.modules) == {"BEVFusionCameraRotation", "PETRCameraRotation", "StreamPETRCameraRotation",
                                "BEVDetCameraRotation", "Sparse4DCameraRotation", "BEVFormerCameraRotation"}
    bev_registry.register(reg)  # again: replaced, no error


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*_3drot.py")), ids=lambda p: p.name)
def test_config_snippets_build(path):
    cfg = runpy.run_path(str(path))
    assert cfg["custom_imports"]["imports"] == ["camrot.adapters.bev_registry"]
    step = dict(cfg["camrot_step"])
    cls = getattr(bev_registry, step.pop("type"))
    obj = cls(**step)
    assert cfg["camrot_step"] in cfg["train_pipeline_head"] and repr(obj).startswith(cls.__name__)


def test_step_errors():
    with pytest.raises(TypeError, match="unknown arguments \\['box_layout'\\]"):
        bev_registry.BEVFusionCameraRotation(yaw=3, box_layout="0.x")
    with pytest.raises(ValueError, match="per_scene=True needs scene_field"):
        bev_registry.Sparse4DCameraRotation(yaw=3, per_scene=True)
    with pytest.raises(ValueError, match="needs key_field"):
        bev_registry.Sparse4DCameraRotation(yaw=3, scene_field="scene_token")


def test_bevfusion_step_equals_the_function(sample):
    res = {**_bevfusion_results(sample), "token": "ca9a282c9e77460f8360f564131a8af5"}
    step = bev_registry.BEVFusionCameraRotation(yaw=8, pitch=4, roll=6, seed=0, key_field="token")
    got = step(dict(res))
    ref = bev.bevfusion(res, step.aug, key=bev_registry._field_key(res, "token"))
    for i in range(6):
        np.testing.assert_array_equal(got["lidar2image"][i], ref["lidar2image"][i])
        np.testing.assert_array_equal(np.asarray(got["img"][i]), np.asarray(ref["img"][i]))
    assert got["ori_shape"] == (1600, 900)


def test_bevdet_step_feeds_prepare_image_inputs_unpatched(sample):
    """The step reads data_path itself and hands back in-memory files that PrepareImageInputs opens."""
    res = bevdet_results(sample)
    res.pop("camrot_images")
    res["cam_names"] = list(CAMERAS)
    X = sample["points"][:, :3].astype(np.float64)

    def errors(out):
        got = prepare_image_inputs(out)
        return {n: colour_error(X, sample["cameras"][n]["image"], sample["cameras"][n]["lidar2img"], got[n][0],
                                intrinsics4(out["curr"]["cams"][n]["cam_intrinsic"]) @ _lidar2cam(out["curr"]["cams"][n]),
                                post=_post(got[n][1])) for n in CAMERAS}

    floor = errors(bev_registry.BEVDetCameraRotation(p=0.0)(dict(res)))
    out = bev_registry.BEVDetCameraRotation(yaw=8, pitch=4, roll=6, seed=0, key_field="sample_idx")(
        {**res, "sample_idx": 4})
    assert "camrot_images" not in out and any(out["camrot"][n]["applied"] for n in CAMERAS)
    _check_floor(errors(out), floor)
