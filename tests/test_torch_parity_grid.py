"""The parity tests of test_torch_parity.py again with grid_sample on the CPU.

On the CPU ``sampling='auto'`` samples maps that need no gradient with the core's OpenCV warps, so
test_torch_parity.py mostly checks that path there; here every transform defaults to
``sampling='grid_sample'`` (the path of autograd and of GPUs), against the same oracle.
"""
from __future__ import annotations

import pytest

pytest.importorskip("torch")

from camrot.torch import sampling  # noqa: E402
from test_torch_parity import *  # noqa: E402,F401,F403  (the same tests, collected again in this module)


@pytest.fixture(autouse=True)
def _grid_sample_default(monkeypatch):
    monkeypatch.setattr(sampling, "DEFAULT_SAMPLING", "grid_sample")


def test_this_module_samples_with_grid_sample(nyu):  # noqa: F811  (nyu: the imported fixture)
    h, w = nyu["images"][0].shape[:2]
    T = torch_transform(nyu["Ks"], nyu["angles"], (h, w), "same")  # noqa: F405
    assert T.sampling == "grid_sample" and not T._opencv()
