"""docs/torch.md's example runs as written."""
from __future__ import annotations

import re

import pytest

from conftest import REPO

pytest.importorskip("torch")


def test_torch_doc_python_blocks_run(tmp_path, monkeypatch):
    blocks = re.findall(r"```python\n(.*?)```", (REPO / "docs" / "torch.md").read_text(), re.S)
    assert blocks
    monkeypatch.chdir(tmp_path)
    for code in blocks:
        exec(compile(code, "docs/torch.md", "exec"), {"__name__": "torch_doc"})
