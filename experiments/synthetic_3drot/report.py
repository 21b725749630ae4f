"""Tables (mean +- std over seeds, per-seed paired deltas) and the error-vs-tilt plot."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .data import ARMS, LABELS

#: the headline metric of each task (lower is better for all of them except 5GRAV)
METRICS = {"depth": ("abs_rel", "rmse", "a1"), "box": ("TRANS", "GRAV", "5GRAV")}
HEADLINE = {"depth": "abs_rel", "box": "TRANS"}


def _arms(runs: list[dict]) -> list[str]:
    present = {r["config"]["arm"] for r in runs}
    return [a for a in ARMS if a in present]


def values(runs: list[dict], task: str, arm: str, tilt: str, metric: str) -> dict[int, float]:
    """seed -> metric value."""
    return {r["config"]["seed"]: r["metrics"][tilt][metric] for r in runs
            if r["config"]["task"] == task and r["config"]["arm"] == arm}


def paired_delta(runs: list[dict], task: str, arm: str, base: str, tilt: str, metric: str) -> dict[int, float]:
    """seed -> relative change of ``arm`` against ``base`` on the same seed, (a - b) / b."""
    a, b = values(runs, task, arm, tilt, metric), values(runs, task, base, tilt, metric)
    return {s: (a[s] - b[s]) / b[s] for s in sorted(set(a) & set(b))}


def _tilts(runs: list[dict], task: str) -> list[str]:
    r = next(r for r in runs if r["config"]["task"] == task)
    return sorted(r["metrics"], key=float)


def table(runs: list[dict], task: str) -> str:
    """Markdown: one row per arm, mean +- std over seeds of each metric at each test tilt."""
    tilts, arms = _tilts(runs, task), _arms([r for r in runs if r["config"]["task"] == task])
    cols = [(t, m) for m in METRICS[task] for t in tilts]
    head = "| arm | seeds | " + " | ".join(f"{m} @ ±{t}°" for t, m in cols) + " |"
    lines = [head, "|" + "---|" * (len(cols) + 2)]
    for arm in arms:
        cells = []
        for t, m in cols:
            v = np.array(list(values(runs, task, arm, t, m).values()))
            cells.append(f"{v.mean():.4g} ± {v.std(ddof=1) if len(v) > 1 else 0:.2g}")
        n = len(values(runs, task, arm, tilts[0], METRICS[task][0]))
        lines.append(f"| {LABELS[arm]} | {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def delta_table(runs: list[dict], task: str, metric: str | None = None) -> str:
    """Markdown: per-seed paired relative deltas of each arm against ``none`` (and 3DRot against 2DRot)."""
    metric = metric or HEADLINE[task]
    tilts = _tilts(runs, task)
    arms = _arms([r for r in runs if r["config"]["task"] == task])
    pairs = [(a, "none") for a in arms if a != "none"]
    if "3drot" in arms and "2drot" in arms:
        pairs.append(("3drot", "2drot"))
    lines = [f"| {metric}: arm vs base | " + " | ".join(f"±{t}°: per seed → mean" for t in tilts) + " |",
             "|" + "---|" * (len(tilts) + 1)]
    for a, b in pairs:
        cells = []
        for t in tilts:
            d = paired_delta(runs, task, a, b, t, metric)
            per = ", ".join(f"{100 * v:+.1f}" for v in d.values())
            cells.append(f"{per} → **{100 * np.mean(list(d.values())):+.1f}%**")
        lines.append(f"| {LABELS[a]} vs {LABELS[b]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(runs: list[dict], task: str, path: Path, metric: str | None = None) -> Path:
    """Error vs test tilt per arm: mean over seeds, a band from the lowest to the highest seed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metric = metric or HEADLINE[task]
    tilts = _tilts(runs, task)
    x = np.array([float(t) for t in tilts])
    fig, ax = plt.subplots(figsize=(5.2, 3.6), dpi=120)
    for arm in _arms([r for r in runs if r["config"]["task"] == task]):
        v = np.array([[values(runs, task, arm, t, metric)[s] for t in tilts]
                      for s in sorted(values(runs, task, arm, tilts[0], metric))])
        line, = ax.plot(x, v.mean(0), marker="o", label=f"{LABELS[arm]} ({len(v)} seeds)")
        ax.fill_between(x, v.min(0), v.max(0), color=line.get_color(), alpha=0.18, lw=0)
    ax.axvspan(0, 2, color="0.9", zorder=0)
    ax.text(0.2, ax.get_ylim()[1], "train\nposes", va="top", fontsize=7, color="0.4")
    ax.set_xlabel("test camera tilt: pitch, roll ~ U(±t) degrees")
    ax.set_ylabel(metric + (" (cm)" if metric == "TRANS" else ""))
    ax.set_title(f"synthetic rooms, {task}: trained at ±2°; bands: seed min to max", fontsize=9)
    ax.set_xticks(x)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def summary(runs: list[dict]) -> str:
    """All tables of all tasks present, as markdown."""
    parts = []
    for task in ("depth", "box"):
        if any(r["config"]["task"] == task for r in runs):
            parts += [f"### {task}", "", table(runs, task), "", "Per-seed paired deltas (%):", "",
                      delta_table(runs, task), ""]
    return "\n".join(parts)
