"""``flow_matrix`` (shared by the adapter and ``camrot verify``) against mmdet3d's own
``apply_3d_transformation`` on every point type: the same rotation, scale, translation and flips,
in any order of ``transformation_3d_flow``."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from mmdet3d.models.layers.fusion_layers import apply_3d_transformation

from camrot.adapters._flow import flow_matrix
from camrot.adapters.mmdet3d import flow_matrix as adapter_flow_matrix
from camrot.verify.layouts import flow_matrix as verify_flow_matrix


@settings(max_examples=60, deadline=None)
@given(coord=st.sampled_from(["LIDAR", "DEPTH", "CAMERA"]),
       ops=st.permutations(["R", "S", "T", "HF", "VF"]).flatmap(lambda p: st.integers(0, 5).map(lambda n: p[:n])),
       hf=st.booleans(), vf=st.booleans(), seed=st.integers(0, 2**31 - 1))
def test_flow_matrix_equals_apply_3d_transformation(coord, ops, hf, vf, seed):
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    meta = dict(transformation_3d_flow=list(ops), pcd_rotation=torch.as_tensor(q, dtype=torch.float32), pcd_horizontal_flip=hf,
                pcd_vertical_flip=vf, pcd_scale_factor=float(rng.uniform(0.9, 1.1)), pcd_trans=rng.normal(size=3))
    X = (rng.normal(size=(20, 3)) * 10).astype(np.float32)   # mmdet3d's points are float32
    want = apply_3d_transformation(torch.as_tensor(X), coord, meta, reverse=False).numpy()
    G = flow_matrix(meta, coord)
    np.testing.assert_allclose(X @ G[:3, :3].T + G[:3, 3], want, atol=1e-4)
    np.testing.assert_allclose(G[3], [0, 0, 0, 1])


def test_one_function_behind_the_adapter_and_verify():
    assert adapter_flow_matrix is flow_matrix and verify_flow_matrix is flow_matrix


def test_unknown_coord_and_op_are_named():
    with pytest.raises(ValueError, match="coord"):
        flow_matrix({}, "BEV")
    with pytest.raises(ValueError, match="'X'"):
        flow_matrix(dict(transformation_3d_flow=["X"]))


@pytest.mark.parametrize("points_type", ["LiDARPoints", "DepthPoints"])
@pytest.mark.parametrize("flip", ["horizontal", "vertical"])
def test_verify_undoes_mmdet3d_flips_of_each_point_type(points_type, flip):
    """camrot verify's reference-frame points: a points object that mmdet3d itself flipped comes back
    to the loaded points, on the flipped axes of its own type."""
    import mmdet3d.structures.points as mp

    from camrot.verify.layouts import state_mmdet3d

    X = np.random.default_rng(1).normal(size=(30, 4)).astype(np.float32) * 10
    pts = getattr(mp, points_type)(torch.as_tensor(X.copy()), points_dim=4)
    pts.flip(flip)
    h = flip == "horizontal"
    results = dict(img=np.zeros((8, 8, 3), np.uint8), lidar2img=np.eye(4), points=pts,
                   transformation_3d_flow=["HF" if h else "VF"], pcd_horizontal_flip=h, pcd_vertical_flip=not h)
    np.testing.assert_allclose(state_mmdet3d(results).points, X[:, :3], atol=1e-6)
