"""camrot.cli.engine: units run once, failures are reported and retried, results do not depend on the engine."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from camrot.cli.engine import is_done, run_units

# `dict` is the unit callable: picklable for the process pool; dict(5) raises TypeError (a failing unit)
UNITS = [("u0", ([("v", 0)],)), ("u1", (5,)), ("u2", ([("v", 2)],)), ("u3", ([("v", 3)],))]


@pytest.mark.parametrize("workers", [1, 2])
def test_units_run_once_and_failures_are_retried(tmp_path: Path, workers: int) -> None:
    done = tmp_path / "done"
    res = {r["name"]: r for r in run_units(dict, UNITS, done, workers=workers, chunk=1)}
    assert set(res) == {"u0", "u1", "u2", "u3"}
    assert "TypeError" in res["u1"]["error"] and not is_done(done, "u1")
    for n in ("u0", "u2", "u3"):
        assert res[n]["v"] == int(n[1]) and is_done(done, n)
        assert json.loads((done / n).read_text())["v"] == int(n[1])     # the marker holds the result
    again = list(run_units(dict, UNITS, done, workers=workers))
    assert [r["name"] for r in again] == ["u1"] and "error" in again[0]     # only the failed unit is redone
    seen = []
    list(run_units(dict, UNITS, done, workers=workers, progress=seen.append))
    assert sum(seen) == 1


def test_bad_engine_options(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="engine"):
        run_units(dict, UNITS, tmp_path, engine="spark")
    with pytest.raises(ValueError, match="chunk"):
        run_units(dict, UNITS, tmp_path, chunk=0)
