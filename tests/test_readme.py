"""The README's quick start runs as written."""
from __future__ import annotations

import re

from conftest import REPO


def test_readme_python_blocks_run(tmp_path, monkeypatch):
    text = (REPO / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks, "the README has a quick start"
    monkeypatch.chdir(tmp_path)
    for code in blocks:
        exec(compile(code, "README.md", "exec"), {"__name__": "readme"})


def test_readme_two_commands_work_in_a_clone(tmp_path):
    """The two commands of "Two commands, on a fresh machine": the extras and the script they name exist,
    the tests need nothing outside the repository, and `camrot demo` runs on the bundled frames alone."""
    import os
    import subprocess
    import sys
    import tomllib

    text = (REPO / "README.md").read_text()
    block = re.search(r"## Two commands, on a fresh machine\n\n```bash\n(.*?)```", text, re.S).group(1)
    lines = [ln.split("#")[0].strip() for ln in block.strip().splitlines()]
    assert lines == ['python3 -m venv .venv && .venv/bin/pip install -e ".[viz]" && .venv/bin/camrot demo',
                     "bash scripts/test.sh"]
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert "viz" in meta["optional-dependencies"] and meta["scripts"]["camrot"] == "camrot.cli:main"
    script = (REPO / "scripts" / "test.sh").read_text()
    for extra in re.search(r'-e "\.\[([a-z,]+)\]"', script).group(1).split(","):
        assert extra in meta["optional-dependencies"], extra
    assert "shared" not in script and "shared" not in (REPO / "tests" / "conftest.py").read_text()
    env = dict(os.environ, PYTHONPATH=str(REPO / "src"))
    r = subprocess.run([sys.executable, "-m", "camrot", "demo", "--frames", "3", "--no-mp4"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert {"grid_kitti.png", "grid_indoor.png", "depth_grid.png", "naive_vs_3drot.png", "demo.json"} <= {
        p.name for p in (tmp_path / "camrot-demo").iterdir()}
