"""camrot.cli.engine: units run once, failures are reported and retried, results do not depend on the engine."""
from __future__ import annotations

import argparse
import functools
import json
import logging
import os
import signal
import time
from pathlib import Path

import pytest

from camrot.cli.engine import (
    MAX_CHUNK,
    TASK_SECONDS,
    Chunker,
    check_ray_address,
    is_done,
    parse_runtime_env,
    run_units,
)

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
    for k in ("chunk", "window", "workers", "ray_cpus"):
        for v in (0, -1, 1.5, True):
            with pytest.raises(ValueError, match=k):
                run_units(dict, UNITS, tmp_path, **{k: v})


# -- unit callables for the pool (module level: the workers import them by name) ----------------------------

def _bounded_unit(done: str, started: str, n_units: int, peers: int, i: int) -> dict:
    """Start, then wait (on files) until `peers` other units run at once (started, no done-marker yet),
    or every unit has started; return how many others ran then."""
    open(os.path.join(started, str(i)), "w").close()
    t0 = time.monotonic()
    while True:
        names = os.listdir(started)
        running = [n for n in names if n != str(i) and not os.path.exists(os.path.join(done, f"u{n}"))]
        if len(running) >= peers or len(names) == n_units or time.monotonic() - t0 > 120:   # 120 s: a hang
            return {"running": len(running)}
        time.sleep(0.005)


def _deep_fail(depth: int) -> dict:
    if depth:
        return _deeper(depth - 1)   # alternating frames: a traceback folds only identical ones
    raise RuntimeError("the innermost frame")


def _deeper(depth: int) -> dict:
    return _deep_fail(depth)


@pytest.mark.parametrize("workers,window", [(2, 1), (3, 2), (2, 8)])
def test_no_more_than_window_tasks_are_in_flight(tmp_path: Path, workers: int, window: int) -> None:
    """A unit that has started and has no done-marker is in flight. Each unit waits until as many units
    run at once as workers and window allow: min(workers, window), never more (all tasks submitted up
    front, as before the window, ran `workers` at once)."""
    done, started = tmp_path / "done", tmp_path / "started"
    started.mkdir()
    n, peers = 10, min(workers, window) - 1
    units = [(f"u{i}", (str(done), str(started), n, peers, i)) for i in range(n)]
    res = list(run_units(_bounded_unit, units, done, workers=workers, chunk=1, window=window))
    assert sorted(r["name"] for r in res) == sorted(name for name, _ in units)
    assert max(r["running"] for r in res) == peers


def test_results_do_not_depend_on_chunking(tmp_path: Path) -> None:
    units = [(f"u{i:03d}", ([("v", i)],)) for i in range(300)]
    markers = {}
    for how, kw in (("serial", dict(workers=1)), ("one", dict(workers=2, chunk=1)), ("auto", dict(workers=2))):
        res = list(run_units(dict, units, tmp_path / how, **kw))
        assert sorted(r["name"] for r in res) == [n for n, _ in units] and not any("error" in r for r in res)
        markers[how] = {p.name: p.read_bytes() for p in (tmp_path / how).iterdir()}
    assert markers["serial"] == markers["one"] == markers["auto"] and len(markers["auto"]) == 300


def test_auto_chunk_grows_for_quick_units_and_stays_balanced() -> None:
    units = [(f"u{i}", ()) for i in range(10_000)]
    ch = Chunker(units, None, slots=2)
    assert len(ch.take()) == 1                       # nothing measured yet
    ch.observe([{"seconds": 1e-5}])                  # 10 us a unit: the largest task
    assert len(ch.take()) == MAX_CHUNK
    ch.observe([{"seconds": TASK_SECONDS / 4}] * 20)  # slower units: smaller tasks
    assert 1 <= len(ch.take()) < MAX_CHUNK
    ch.observe([{"seconds": 60.0}] * 50)              # one unit fills a task
    assert len(ch.take()) == 1
    fixed = Chunker(units[:10], 4, slots=2)
    assert [len(fixed.take()) for _ in range(4)] == [4, 4, 2, 0]
    tail = Chunker(units[:40], None, slots=2)
    tail.observe([{"seconds": 1e-6}])
    assert len(tail.take()) == 10                    # never more than 1/(2 slots) of what is left


@pytest.mark.parametrize("workers", [1, 2])
def test_failure_trace_is_complete(tmp_path: Path, workers: int, caplog) -> None:
    with caplog.at_level(logging.INFO, logger="camrot.cli.engine"):
        res = list(run_units(_deep_fail, [("deep", (20,))], tmp_path / "d", workers=workers))
    assert res[0]["error"] == "RuntimeError: the innermost frame"
    assert res[0]["trace"].count(", in _deep_fail") == 21   # every frame (it was cut at 6)
    assert res[0]["trace"] in caplog.text                    # and the driver logs it whole (camrot -v)


def test_a_dead_worker_is_reported_not_raised(tmp_path: Path, caplog) -> None:
    """A worker killed mid-unit (os._exit, as the OOM killer would) breaks the pool: its units are reported
    as failed, the rest are left for a rerun, and nothing raises."""
    units = [("dies", (3,)), *[(f"u{i}", ([("v", i)],)) for i in range(3)]]
    fns = {"dies": os._exit}
    res = list(run_units(functools.partial(_by_name, fns), [(n, (n, *a)) for n, a in units], tmp_path / "d",
                         workers=2, chunk=1, window=1))
    by = {r["name"]: r for r in res}
    assert "BrokenProcessPool" in by["dies"]["error"] and not is_done(tmp_path / "d", "dies")
    assert "process pool broke" in caplog.text
    again = {r["name"] for r in run_units(dict, units[1:], tmp_path / "d", workers=2)}
    assert again == {n for n, _ in units[1:]} - {r["name"] for r in res if "error" not in r}


def _by_name(fns: dict, name: str, *args: object) -> dict:
    return fns.get(name, dict)(*args)


def test_ray_address_nothing_answers_at_is_refused_fast(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"--ray-address 127\.0\.0\.1:9: no Ray cluster there"):
        run_units(dict, UNITS, tmp_path, engine="ray", ray_address="127.0.0.1:9")
    for bad in ("nohost", "host:port", "127.0.0.1:99999", ":80"):
        with pytest.raises(ValueError, match="is not HOST:PORT"):
            check_ray_address(bad)
    check_ray_address(None)
    check_ray_address("auto")


def test_runtime_env_parsing(tmp_path: Path) -> None:
    assert parse_runtime_env('{"pip": ["camrot"]}') == {"pip": ["camrot"]}
    (tmp_path / "env.json").write_text('{"env_vars": {"A": "1"}}')
    (tmp_path / "env.yaml").write_text("working_dir: .\npy_modules: [a]\n")
    assert parse_runtime_env(str(tmp_path / "env.json")) == {"env_vars": {"A": "1"}}
    assert parse_runtime_env(str(tmp_path / "env.yaml")) == {"working_dir": ".", "py_modules": ["a"]}
    (tmp_path / "list.json").write_text("[1]")
    for text, msg in (('{"pip": [', "not valid JSON"), (str(tmp_path / "list.json"), "must be a JSON object"),
                      (str(tmp_path / "missing.json"), "neither inline JSON nor a file")):
        with pytest.raises(argparse.ArgumentTypeError, match=msg):
            parse_runtime_env(text)
    with pytest.raises(TypeError, match="ray_runtime_env"):
        run_units(dict, UNITS, tmp_path, engine="ray", ray_runtime_env="pip")


@pytest.mark.parametrize("listener", [None, "0.0.0.0"])
def test_cli_unreachable_ray_address_is_a_one_line_error(camrot_data: Path, tmp_path: Path, capsys,
                                                         listener: str | None) -> None:
    """Nothing at the address (port 9), or a port that listens but is not Ray: exit code 2 and one line
    naming the address (ray.init alone retried for minutes). Bad input, refused before any unit ran."""
    import socket

    from camrot.cli import main

    with socket.socket() as s:
        if listener:
            s.bind((listener, 0))
            s.listen(4)
        address = f"127.0.0.1:{s.getsockname()[1] if listener else 9}"
        rc = main(["augment", str(camrot_data / "omni3d_sunrgbd"), "--out", str(tmp_path / "o"), "--no-progress",
                   "--engine", "ray", "--ray-address", address])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert err.startswith(f"camrot augment: --ray-address {address}: no Ray cluster there"), err
    assert not list((tmp_path / "o").rglob("*.jpg"))


@pytest.fixture
def python_sigint():
    """Python's own Ctrl-C handler for the test: a shell's background job (nohup, `cmd &`) starts pytest
    with SIGINT ignored, and then the SIGINT these tests send would do nothing."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


def _sigint_at(pid: int, at: str, name: str, times: int = 1) -> dict:
    """A unit that, when it is unit `at`, sends SIGINT to process `pid` (the driver) `times` times."""
    if name == at:
        for _ in range(times):
            os.kill(pid, signal.SIGINT)
    return {"v": name}


@pytest.mark.parametrize("workers", [1, 2])
def test_ctrl_c_stops_after_the_units_in_flight(tmp_path: Path, workers: int, python_sigint: None) -> None:
    """SIGINT to the driver while units run: the results in flight still come out, then KeyboardInterrupt;
    no more units start; their markers are kept, and a rerun does the rest."""
    done = tmp_path / "d"
    units = [(f"u{i:02d}", (os.getpid(), "u03", f"u{i:02d}")) for i in range(30)]
    got = []
    with pytest.raises(KeyboardInterrupt):
        for r in run_units(_sigint_at, units, done, workers=workers, chunk=1, window=2):
            got.append(r["name"])
    assert "u03" in got and len(got) < 30 and not any("error" in n for n in got)
    assert sorted(p.name for p in done.iterdir() if not p.name.startswith(".")) == sorted(got)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler   # the handler is given back
    rest = [r["name"] for r in run_units(dict, [(n, ([("v", n)],)) for n, _ in units], done, workers=workers)]
    assert sorted(rest + got) == [n for n, _ in units]


def test_a_second_ctrl_c_stops_an_in_process_unit_at_once(tmp_path: Path, python_sigint: None) -> None:
    done = tmp_path / "d"
    units = [(f"u{i}", (os.getpid(), "u1", f"u{i}", 2)) for i in range(4)]
    got = []
    with pytest.raises(KeyboardInterrupt):
        for r in run_units(_sigint_at, units, done, workers=1):
            got.append(r["name"])
    assert got == ["u0"] and not is_done(done, "u1")   # u1 was stopped inside, before its marker


@pytest.mark.slow
def test_ray_ctrl_c_cancels_and_shuts_down(tmp_path: Path, python_sigint: None) -> None:
    """SIGINT to the driver while Ray tasks run: the tasks are cancelled, the Ray it started is shut down,
    KeyboardInterrupt comes out, and a rerun does exactly the units without a marker."""
    if os.environ.get("CI"):   # CI installs camrot[ray]: the Ray engine must be tested there, never skipped
        import ray
    else:
        ray = pytest.importorskip("ray", reason="pip install 'camrot[ray]' to test the Ray engine")
    done = tmp_path / "d"
    units = [(f"u{i:03d}", (os.getpid(), "u003", f"u{i:03d}")) for i in range(200)]
    here = Path(__file__).resolve().parent   # Ray's workers import this module's unit through the runtime_env
    env = {"env_vars": {"PYTHONPATH": os.pathsep.join([str(here), str(here.parent / "src")])}}
    got = []
    with pytest.raises(KeyboardInterrupt):
        for r in run_units(_sigint_at, units, done, engine="ray", ray_cpus=2, chunk=1, ray_runtime_env=env):
            assert "error" not in r, r
            got.append(r["name"])
    assert not ray.is_initialized()
    marked = {p.name for p in done.iterdir() if not p.name.startswith(".")}
    assert set(got) <= marked and len(marked) < 200
    rest = [r["name"] for r in run_units(dict, [(n, ([("v", n)],)) for n, _ in units], done, workers=1)]
    assert sorted(rest) == sorted(set(n for n, _ in units) - marked)
