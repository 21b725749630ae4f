"""Run many independent units, resumably: in this process, in a local process pool, or as Ray tasks.

A unit is ``(name, args)``; ``fn(*args) -> dict`` does its work (writing its files atomically).
After it succeeds a done-marker ``done_dir/<name>`` (the result as JSON) is written last, so a
rerun skips finished units and a killed or interrupted run loses at most the units in flight.
A unit that raises is reported (``{"name", "error", "trace"}``) and not marked done; it never
stops the others. ``fn`` must be picklable (a module-level function or a ``functools.partial``
of one) for the pool and Ray engines. Results do not depend on the engine or its order.
"""
from __future__ import annotations

import json
import logging
import signal
import sys
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from ..io.files import atomic_write

log = logging.getLogger("camrot.cli.engine")

Unit = tuple[str, tuple]
ENGINES = ("local", "ray")


def is_done(done_dir: Path, name: str) -> bool:
    return (Path(done_dir) / name).exists()


def run_one(fn: Callable[..., dict], done_dir: str, unit: Unit) -> dict:
    """Do one unit unless its done-marker exists; never raises (errors come back in the dict)."""
    name, args = unit
    marker = Path(done_dir) / name
    if marker.exists():
        return dict(name=name, skipped=True)
    t0 = time.perf_counter()
    try:
        res = dict(fn(*args))
        res["name"] = name
        atomic_write(marker, json.dumps(res))
        res["seconds"] = time.perf_counter() - t0
        return res
    except Exception as e:  # reported and skipped, never fatal
        return dict(name=name, error=f"{type(e).__name__}: {e}", trace=traceback.format_exc(limit=6))


def run_chunk(fn: Callable[..., dict], done_dir: str, units: Sequence[Unit]) -> list[dict]:
    return [run_one(fn, done_dir, u) for u in units]


def _chunks(units: Sequence[Unit], size: int) -> Iterator[list[Unit]]:
    for i in range(0, len(units), size):
        yield list(units[i:i + size])


def _ignore_sigint() -> None:
    # workers leave Ctrl-C to the parent, which stops handing out work and lets running chunks finish
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def serial(fn: Callable[..., dict], units: Sequence[Unit], done_dir: str, progress: Callable[[int], None]
           ) -> Iterator[dict]:
    for u in units:
        r = run_one(fn, done_dir, u)
        progress(1)
        yield r


def local_pool(fn: Callable[..., dict], units: Sequence[Unit], done_dir: str, progress: Callable[[int], None],
               workers: int, chunk: int) -> Iterator[dict]:
    import multiprocessing as mp

    # forkserver/spawn: a clean interpreter per worker (fork after threads is unsafe)
    method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(method), initializer=_ignore_sigint)
    try:
        pending = {ex.submit(run_chunk, fn, done_dir, c): len(c) for c in _chunks(units, chunk)}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                progress(pending.pop(fut))
                yield from fut.result()
    finally:  # on Ctrl-C too: cancel what has not started, let the running chunks finish their files
        ex.shutdown(wait=True, cancel_futures=True)


def ray_tasks(fn: Callable[..., dict], units: Sequence[Unit], done_dir: str, progress: Callable[[int], None],
              address: str | None, num_cpus: int | None, chunk: int) -> Iterator[dict]:
    try:
        import ray
    except ImportError as e:
        raise ValueError("--engine ray needs Ray: pip install 'camrot[ray]'") from e
    started = False
    if not ray.is_initialized():
        kw: dict[str, Any] = dict(include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING)
        if address:
            kw["address"] = address
        elif num_cpus:
            kw["num_cpus"] = num_cpus
        ray.init(**kw)
        started = True
    refs: dict = {}
    try:
        task = ray.remote(num_cpus=1)(run_chunk)
        refs = {task.remote(fn, done_dir, c): len(c) for c in _chunks(units, chunk)}
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                progress(refs.pop(ref))
                yield from ray.get(ref)
    finally:
        for ref in refs:  # interrupted: drop what has not run (a unit in flight writes atomically)
            ray.cancel(ref)
        if started:
            ray.shutdown()


def run_units(fn: Callable[..., dict], units: Sequence[Unit], done_dir: str | Path, *, engine: str = "local",
              workers: int | None = None, chunk: int = 4, progress: Callable[[int], None] = lambda n: None,
              ray_address: str | None = None, ray_cpus: int | None = None) -> Iterator[dict]:
    """Yield one result dict per unit not yet done (``workers=1``: in this process)."""
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    done_dir = str(done_dir)
    todo = [u for u in units if not is_done(Path(done_dir), u[0])]
    if not todo:
        return iter(())
    if engine == "ray":
        return ray_tasks(fn, todo, done_dir, progress, ray_address, ray_cpus, chunk)
    import os
    workers = workers if workers is not None else min(os.cpu_count() or 1, 8)
    if workers <= 1:
        return serial(fn, todo, done_dir, progress)
    return local_pool(fn, todo, done_dir, progress, workers, chunk)


class Progress:
    """A tqdm bar on stderr (``enabled=None``: only when stderr is a terminal); ``progress(n)`` adds n."""

    def __init__(self, total: int, initial: int = 0, enabled: bool | None = True, desc: str = "",
                 unit: str = "it") -> None:
        self.bar = None
        if enabled is None:
            enabled = sys.stderr.isatty()
        if enabled:
            try:
                from tqdm import tqdm
                self.bar = tqdm(total=total, initial=initial, unit=unit, desc=desc, file=sys.stderr)
            except ImportError:
                log.info("install tqdm for a progress bar")
        self.n, self.total = initial, total

    def __call__(self, k: int) -> None:
        self.n += k
        if self.bar is not None:
            self.bar.update(k)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
