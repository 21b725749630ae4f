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
