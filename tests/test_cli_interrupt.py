"""Ctrl-C on `camrot augment`: rc 130 every time, never a hang, and the resumed output is byte-identical.

SIGINT goes to the whole process group, as a terminal's Ctrl-C does (the pool's workers get it too).
Every wait is on a file the run writes (its config, its done-markers), never on a sleep; the
timeouts only turn a hang into a failure.
"""
from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from camrot.cli import main
from camrot.cli.augment import STATE

REPO = Path(__file__).resolve().parents[1]
HANG = 180.0   # seconds: only a hang gets near this (a run here takes a few seconds)


def _tree(root: Path) -> dict[str, bytes]:
    """Every output file except the run's own bookkeeping."""
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and not p.relative_to(root).as_posix().startswith(STATE + "/")}


def _n_done(out: Path) -> int:
    d = out / STATE / "done"
    return sum(1 for p in d.iterdir() if not p.name.startswith(".")) if d.is_dir() else 0


class _Run:
    """`camrot -v augment ...` in its own process group; its stderr is read as it comes (``started`` is set
    when the engine logs that its pool starts)."""

    def __init__(self, src: Path, out: Path, opts: list[str]) -> None:
        env = dict(os.environ, PYTHONPATH=str(REPO / "src"), OMP_NUM_THREADS="1")
        cmd = [sys.executable, "-m", "camrot", "-v", "augment", str(src), "--out", str(out), "--no-progress", *opts]
        # a shell's background job (nohup, `cmd &`) inherits SIGINT ignored, and Python then never raises
        # KeyboardInterrupt: give the child the default disposition, as a terminal's foreground job has
        self.proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                     start_new_session=True,
                                     preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        self.lines: list[str] = []
        self.started = threading.Event()
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        for line in self.proc.stderr:
            self.lines.append(line)
            if "a pool of" in line:
                self.started.set()
        self.started.set()   # it exited

    def wait_for(self, cond, what: str) -> None:
        t0 = time.monotonic()
        while not cond():
            if self.proc.poll() is not None:
                return   # it finished (or failed) first: the exit code tells
            if time.monotonic() - t0 > HANG:
                self.proc.kill()
                raise AssertionError(f"waited {HANG:.0f} s for {what}")
            time.sleep(0.005)

    def interrupt(self) -> tuple[int, str]:
        """Ctrl-C to the process group; (exit code, stderr)."""
        try:
            os.killpg(self.proc.pid, signal.SIGINT)
        except ProcessLookupError:   # it exited before the Ctrl-C: its exit code and stderr say why
            pass
        try:
            self.proc.wait(timeout=HANG)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
            raise AssertionError("camrot augment did not exit after Ctrl-C (deadlock?)") from None
        self.reader.join(timeout=HANG)
        return self.proc.returncode, "".join(self.lines)


@pytest.mark.slow
def test_ctrl_c_stops_cleanly_and_resumes(camrot_data: Path, tmp_path: Path) -> None:
    """rc 130, a message, no traceback, and a rerun of the same command completes to the same files as an
    uninterrupted run."""
    copies = 24
    opts = ["--copies", str(copies), "--yaw", "6", "--pitch", "4", "--roll", "5", "--p", "1", "--chunk", "1"]
    ref, out = tmp_path / "ref", tmp_path / "int"
    assert main(["augment", str(camrot_data / "kitti"), "--out", str(ref), "--no-progress", *opts,
                 "--workers", "1"]) == 0
    run = _Run(camrot_data / "kitti", out, [*opts, "--workers", "2"])
    run.wait_for(lambda: _n_done(out) >= 2, "2 done units")
    rc, err = run.interrupt()
    assert rc == 130, err
    assert "interrupted" in err and "resume" in err and "Traceback" not in err
    assert _n_done(out) < 2 * copies
    assert main(["augment", str(camrot_data / "kitti"), "--out", str(out), "--no-progress", *opts,
                 "--workers", "1"]) == 0
    assert not list(out.rglob(".*.tmp"))
    assert _tree(out) == _tree(ref)


@pytest.mark.slow
def test_twenty_interrupts_at_random_moments(camrot_data: Path, tmp_path: Path) -> None:
    """20 Ctrl-Cs into one run on the process-pool engine, each at a random moment: while the pool starts
    (as soon as the engine logs it) or after 1-4 more units are done. rc 130 every time, and
    the output, completed by a last rerun, equals an uninterrupted run's byte for byte."""
    src = camrot_data / "omni3d_sunrgbd"
    opts = ["--copies", "240", "--p", "1", "--mirror", "0.5"]
    ref, out = tmp_path / "ref", tmp_path / "int"
    assert main(["augment", str(src), "--out", str(ref), "--no-progress", *opts, "--workers", "1"]) == 0
    rng = random.Random(20)
    codes = []
    for i in range(20):
        before = _n_done(out)
        more = rng.choice([0, 1, 1, 2, 3, 4])   # 0: while the pool starts up
        chunk = rng.choice(["1", "2", None])     # None: tasks sized by the engine
        run = _Run(src, out, [*opts, "--workers", "2", *(["--chunk", chunk] if chunk else [])])
        run.wait_for(lambda: run.started.is_set() and _n_done(out) >= before + more, f"{more} more done units")
        rc, err = run.interrupt()
        codes.append(rc)
        assert rc == 130, f"interrupt {i} (after {more} more units, chunk {chunk}): rc {rc}\n{err}"
        assert "Traceback" not in err, err
    assert codes == [130] * 20
    assert _n_done(out) < 240, "the interrupts came too late to test anything"
    assert main(["augment", str(src), "--out", str(out), "--no-progress", *opts, "--workers", "2"]) == 0
    assert not list(out.rglob(".*.tmp"))
    assert _tree(out) == _tree(ref)
