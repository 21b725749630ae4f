"""Tables (mean +- std over seeds, paired 95 % confidence intervals over seeds), the all-arms figure,
and the README / docs text, all from the runs' JSONL records.

A run's *variant* is its arm plus its training tilt when that is not the design's +-2 deg (the
wide-train control and the no-shift setting). Paired differences are relative, ``(a - b) / b`` on
the same seed (same rooms, initial weights and batch order); their 95 % interval is the Student
t-interval over seeds. A difference is *decided* when that interval excludes 0.
"""
from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from .data import ARMS, LABELS

#: the headline metric of each task (lower is better for all of them except a1, 5GRAV, AP3D and AP3D@25)
METRICS = {"depth": ("abs_rel", "rmse", "a1"), "box": ("TRANS", "GRAV", "5GRAV"),
           "det": ("AP3D", "AP3D@25", "TRANS", "HEAD")}
HEADLINE = {"depth": "abs_rel", "box": "TRANS", "det": "AP3D"}
TRAIN_TILT = 2.0
#: Student t quantiles t(0.975, df) for df = 1..30 (the 95 % two-sided interval; scipy is not a dependency)
T975 = (12.706205, 4.302653, 3.182446, 2.776445, 2.570582, 2.446912, 2.364624, 2.306004, 2.262157, 2.228139,
        2.200985, 2.178813, 2.160369, 2.144787, 2.131450, 2.119905, 2.109816, 2.100922, 2.093024, 2.085963,
        2.079614, 2.073873, 2.068658, 2.063899, 2.059539, 2.055529, 2.051831, 2.048407, 2.045230, 2.042272)

#: (variant, base): the comparisons of the published table, in order, with what each one tests
COMPARISONS = (
    ("3drot", "none", "3DRot against no augmentation"),
    ("3drot", "2drot", "3DRot against the paper's 2DRot"),
    ("3drot", "2drot_shift", "3DRot against the best 2D pipeline (roll + pitch shift)"),
    ("3drot", "3drot_approx", "the exact depth update (same warps, values updated or not)"),
    ("oracle", "3drot", "how far 3DRot is from true renders at its poses"),
    ("3drot_mirror", "3drot", "adding the chirality-safe mirror"),
    ("2drot", "none", "2DRot against no augmentation"),
    ("2drot_shift", "none", "2DRot + shift against no augmentation"),
    ("3drot_approx", "none", "3DRot-approx against no augmentation"),
    ("3drot_roll", "2drot", "roll-only 3DRot against 2DRot (the control: nearly equal)"),
    ("oracle", "none", "oracle against no augmentation"),
    ("none@10", "none", "wide-train control: true renders at +-10 deg, no augmentation"),
    ("3drot", "none@10", "3DRot against training on wide poses"),
    ("3drot@8", "none@8", "no-shift setting: train and test at +-8 deg"),
)

#: the issue's bounds (CI asserts them): (variant, base, test tilt, bound on the mean paired change)
BOUNDS = (("3drot", "none", "10", -0.10), ("3drot", "2drot", "10", -0.07), ("3drot", "none", "2", 0.05))


def variant(r: dict) -> str:
    c = r["config"]
    t = float(c.get("train_tilt", TRAIN_TILT))
    return c["arm"] if t == TRAIN_TILT else f"{c['arm']}@{t:g}"


def label(v: str) -> str:
    arm, _, t = v.partition("@")
    return LABELS[arm] + (f", trained at ±{t}°" if t else "")


def _variants(runs: list[dict]) -> list[str]:
    present = {variant(r) for r in runs}
    order = {a: i for i, a in enumerate(ARMS)}
    return sorted(present, key=lambda v: (("@" in v), float(v.partition("@")[2] or 0), order[v.partition("@")[0]]))


def _task(runs: list[dict], task: str) -> list[dict]:
    return [r for r in runs if r["config"]["task"] == task]


def values(runs: list[dict], task: str, var: str, tilt: str, metric: str) -> dict[int, float]:
    """seed -> metric value of a variant (seeds whose run has that test tilt)."""
    return {r["config"]["seed"]: r["metrics"][tilt][metric] for r in _task(runs, task)
            if variant(r) == var and tilt in r["metrics"]}


def paired_delta(runs: list[dict], task: str, arm: str, base: str, tilt: str, metric: str) -> dict[int, float]:
    """seed -> relative change of variant ``arm`` against ``base`` on the same seed, (a - b) / b."""
    a, b = values(runs, task, arm, tilt, metric), values(runs, task, base, tilt, metric)
    return {s: (a[s] - b[s]) / b[s] for s in sorted(set(a) & set(b))}


def paired_ci(deltas: list[float] | np.ndarray) -> tuple[float, float, float]:
    """(mean, low, high): the 95 % Student t-interval of the mean of paired differences (2 to 31 of them)."""
    d = np.asarray(deltas, dtype=np.float64)
    if d.ndim != 1 or not 2 <= len(d) <= len(T975) + 1:
        raise ValueError(f"deltas must hold 2 to {len(T975) + 1} paired differences, got shape {d.shape}")
    m, se = float(d.mean()), float(d.std(ddof=1) / np.sqrt(len(d)))
    h = T975[len(d) - 2] * se
    return m, m - h, m + h


def _tilts(runs: list[dict]) -> list[str]:
    return sorted({t for r in runs for t in r["metrics"]}, key=float)


def table(runs: list[dict], task: str) -> str:
    """Markdown: one row per variant, mean +- std over seeds of each metric at each test tilt."""
    runs = _task(runs, task)
    tilts = _tilts(runs)
    cols = [(t, m) for m in METRICS[task] for t in tilts]
    lines = ["| arm | seeds | " + " | ".join(f"{m} @ ±{t}°" for t, m in cols) + " |", "|" + "---|" * (len(cols) + 2)]
    for var in _variants(runs):
        cells = []
        for t, m in cols:
            v = np.array(list(values(runs, task, var, t, m).values()))
            cells.append(f"{v.mean():.4g} ± {v.std(ddof=1) if len(v) > 1 else 0:.2g}" if len(v) else "—")
        n = len({r["config"]["seed"] for r in runs if variant(r) == var})
        lines.append(f"| {label(var)} | {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _cell(d: dict[int, float]) -> str:
    if not d:
        return "—"
    if len(d) == 1:
        return f"{100 * d[min(d)]:+.1f} (1)"
    m, lo, hi = paired_ci(list(d.values()))
    decided = "**" if lo > 0 or hi < 0 else ""
    return f"{decided}{100 * m:+.1f}{decided} [{100 * lo:+.1f}, {100 * hi:+.1f}] ({len(d)})"


def ci_table(runs: list[dict], task: str = "depth", metric: str | None = None) -> str:
    """Markdown: each comparison's mean paired change (%) with its 95 % t-interval and the number of
    seeds; bold where the interval excludes 0 (decided); one seed: its change, no interval."""
    metric = metric or HEADLINE[task]
    runs = _task(runs, task)
    tilts, present = _tilts(runs), set(_variants(runs))
    lines = [f"| {metric}, paired change (%) | tests | " + " | ".join(f"±{t}°" for t in tilts) + " |",
             "|" + "---|" * (len(tilts) + 2)]
    for a, b, what in COMPARISONS:
        if a in present and b in present:
            cells = [_cell(paired_delta(runs, task, a, b, t, metric)) for t in tilts]
            lines.append(f"| {label(a)} vs {label(b)} | {what} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def delta_table(runs: list[dict], task: str, metric: str | None = None) -> str:
    """Markdown: the per-seed paired relative changes of each comparison, then their mean."""
    metric = metric or HEADLINE[task]
    runs = _task(runs, task)
    tilts, present = _tilts(runs), set(_variants(runs))
    pairs = [(a, b) for a, b, _ in COMPARISONS if a in present and b in present]
    lines = [f"| {metric}: arm vs base | " + " | ".join(f"±{t}°: per seed → mean" for t in tilts) + " |",
             "|" + "---|" * (len(tilts) + 1)]
    for a, b in pairs:
        cells = []
        for t in tilts:
            d = paired_delta(runs, task, a, b, t, metric)
            per = ", ".join(f"{100 * v:+.1f}" for v in d.values())
            cells.append(f"{per} → **{100 * np.mean(list(d.values())):+.1f}%**" if d else "—")
        lines.append(f"| {label(a)} vs {label(b)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _bound_name(a: str, b: str, t: str) -> str:
    return f"{label(a)} vs {label(b)} at ±{t}°"


def bounds(runs: list[dict], task: str = "depth") -> list[tuple[str, float, float, bool]]:
    """The issue's bounds: (description, bound, measured mean paired change, held)."""
    out = []
    for a, b, t, bound in BOUNDS:
        d = paired_delta(runs, task, a, b, t, HEADLINE[task])
        if d:
            m = float(np.mean(list(d.values())))
            out.append((_bound_name(a, b, t), bound, m, m <= bound))
    return out


def environments(runs: list[dict]) -> str:
    """Markdown: the distinct (torch, numpy, OpenCV, CPU, threads) of the runs, with run counts."""
    keys = ("torch", "numpy", "opencv", "python", "cpu", "torch_threads", "deterministic")
    seen: dict[tuple, int] = {}
    for r in runs:
        e = r.get("env") or {}
        k = tuple(e.get(x, "?") for x in keys)
        seen[k] = seen.get(k, 0) + 1
    lines = ["| " + " | ".join(keys) + " | runs |", "|" + "---|" * (len(keys) + 1)]
    lines += ["| " + " | ".join(str(x) for x in k) + f" | {n} |" for k, n in seen.items()]
    return "\n".join(lines)


def runtime_table(runs: list[dict]) -> str:
    """Markdown: per variant, the runs, mean process CPU seconds (where recorded) and the wall-clock
    training seconds (min to max; they depend on the machine's load)."""
    lines = ["| arm | runs | CPU s per run (mean, runs recording it) | training wall s (min–max) |", "|---|---|---|---|"]
    for var in _variants(runs):
        rs = [r for r in runs if variant(r) == var]
        cpu = [r["cpu_s"] for r in rs if r.get("cpu_s")]
        wall = [r["train_s"] for r in rs]
        c = f"{np.mean(cpu):.0f} ({len(cpu)})" if cpu else "—"
        lines.append(f"| {label(var)} | {len(rs)} | {c} | {min(wall):.0f}–{max(wall):.0f} |")
    return "\n".join(lines)


def plot(runs: list[dict], task: str, path: Path, metric: str | None = None) -> Path:
    """One figure, every variant against the test tilt: left the mean metric over seeds, right the
    mean paired change against ``none`` (a rotation arm trained at another tilt: against ``none`` at that
    tilt) with its 95 % t-interval."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metric = metric or HEADLINE[task]
    runs = _task(runs, task)
    tilts = _tilts(runs)
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(10, 4.2), dpi=110)
    for i, var in enumerate(_variants(runs)):
        xs = [float(t) for t in tilts if values(runs, task, var, t, metric)]
        ys = [np.mean(list(values(runs, task, var, f"{x:g}", metric).values())) for x in xs]
        style = dict(marker="os^vD<>ph*"[i % 10], ls="--" if "@" in var else "-", lw=1.2, ms=4,
                     color=plt.get_cmap("tab20")(i % 20))
        ax0.plot(xs, ys, label=label(var), **style)
        if var == "none":
            continue
        arm, _, t = var.partition("@")
        base = f"none@{t}" if t and arm != "none" else "none"      # a rotation arm against none at its tilt
        pts = [(x, paired_delta(runs, task, var, base, f"{x:g}", metric)) for x in xs]
        # one seed: the point alone, no interval
        pts = [(x, paired_ci(list(d.values())) if len(d) >= 2 else (d[min(d)],) * 3) for x, d in pts if d]
        if pts:
            off = 0.12 * (i - len(_variants(runs)) / 2)
            x = np.array([p[0] for p in pts]) + off
            m, lo, hi = (np.array([100 * p[1][k] for p in pts]) for k in range(3))
            ax1.errorbar(x, m, yerr=[m - lo, hi - m], capsize=2, **style)
    ax1.axhline(0, color="0.5", lw=0.8)
    for ax in (ax0, ax1):
        ax.axvspan(0, TRAIN_TILT, color="0.92", zorder=0)
        ax.set_xticks([float(t) for t in tilts])
        ax.set_xlabel("test camera tilt: pitch, roll ~ U(±t) degrees")
        ax.grid(alpha=0.3)
    ax0.set_ylabel(f"{metric} (mean over seeds)")
    ax1.set_ylabel(f"{metric}: paired change vs none (%), 95% CI")
    ax1.set_title("paired change vs none trained at the same tilt (t-interval over seeds)", fontsize=9)
    ax1.text(0.02, 0.02, "no bar: one seed", transform=ax1.transAxes, fontsize=7, color="0.4")
    ax0.set_title(f"synthetic rooms, {task}: trained at ±{TRAIN_TILT:g}° unless stated", fontsize=9)
    ax0.legend(fontsize=6.5)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def _mean_delta(runs: list[dict], a: str, b: str, t: str, task: str = "depth") -> str:
    d = paired_delta(runs, task, a, b, t, HEADLINE[task])
    if not d:
        return "n/a (not run)"
    if len(d) == 1:
        return f"{100 * d[min(d)]:+.1f} % (one seed)"
    m, lo, hi = paired_ci(list(d.values()))
    return f"{100 * m:+.1f} % [{100 * lo:+.1f}, {100 * hi:+.1f}]"


def readme_paragraph(runs: list[dict]) -> str:
    """The README's experiment paragraph, from the runs."""
    runs = _task(runs, "depth")
    n = len(paired_delta(runs, "depth", "3drot", "none", "10", "abs_rel"))
    c = runs[0]["config"]
    held = all(ok for *_, ok in bounds(runs))
    f = _mean_delta
    return (
        f"`python -m experiments.synthetic_3drot --plan table` renders indoor rooms with an exact numpy ray "
        f"caster (NYU-scaled K), checks that 3DRot of a render *is* the render from the rotated camera (depth "
        f"median error 0.4 %, cuboids exact to 1e-15; 2DRot: 5.8 %), and trains a tiny U-Net for depth "
        f"({c['width']} × {c['height']} images, {c['iters']} iterations of {c['batch']}) at camera tilts of ±2°, "
        f"testing at ±2°, ±10° and ±15°. Paired over {n} seed{'s' if n > 1 else ''} (mean change of abs_rel; "
        f"95 % t-interval where there are two or more), at ±10° 3DRot (pitch and roll ±8°) changes abs_rel by "
        f"{f(runs, '3drot', 'none', '10')} against no augmentation, by {f(runs, '3drot', '2drot', '10')} "
        f"against the paper's 2DRot, by {f(runs, '3drot', '2drot_shift', '10')} against 2DRot plus the pitch's "
        f"image shift and by {f(runs, '3drot', '3drot_approx', '10')} against the same warps without the "
        f"depth-value update, while training on true renders at 3DRot's poses (the oracle) changes it by "
        f"{f(runs, 'oracle', 'none', '10')}; at the training poses 3DRot changes it by "
        f"{f(runs, '3drot', 'none', '2')}. "
        + ("The issue's bounds (≤ −10 % vs none, ≤ −7 % vs 2DRot at ±10°, ≤ +5 % at ±2°) hold. " if held else
           "The issue's bounds (≤ −10 % vs none, ≤ −7 % vs 2DRot at ±10°, ≤ +5 % at ±2°) do not hold at this "
           "size. ")
        + f"Where training and test share one pose distribution (±8°), 3DRot changes abs_rel at ±8° by "
        f"{f(runs, '3drot@8', 'none@8', '8')}. Round one (64 × 48, 1000 iterations of 32, three seeds, "
        f"±10° on three axes) measured −10.7 % against none and −7.0 % against 2DRot at ±10°, +6.3 % at ±2°. "
        f"A tiny model on clean synthetic rooms, on a CPU budget: not the size of any gain on real data. "
        f"Set-up, every arm, confidence intervals, the runtimes and what the experiment does not show: "
        f"[docs/experiments.md](docs/experiments.md).")


def _seeds(runs: list[dict], task: str, a: str, b: str, t: str) -> str:
    n = len(paired_delta(runs, task, a, b, t, HEADLINE[task]))
    return f"{n} seed{'s' if n != 1 else ''}"


#: how round three got its seeds (the README paragraph says it wherever the bounds are claimed)
ROUND3_SEEDS_NOTE = ("Seeds 5-9 were added after seeds 0-4 had missed the 2DRot bound by 0.2 points (-6.8 %); "
                     "the 10-seed result is published whatever it gave. ")


def _spanned(runs: list[dict], task: str = "depth") -> str:
    """', though the 95 % interval of <bound> [and of <bound>] spans its bound' naming each bound of
    :data:`BOUNDS` whose interval reaches past it, or ''."""
    out = []
    for a, b, t, bound in BOUNDS:
        d = paired_delta(runs, task, a, b, t, HEADLINE[task])
        if len(d) > 1 and paired_ci(list(d.values()))[2] > bound:
            out.append(_bound_name(a, b, t))
    return f", though the 95 % interval of {' and of '.join(out)} spans its bound" if out else ""


def readme_paragraph3(round3: list[dict], round2: list[dict], det: list[dict]) -> str:
    """The README's experiment paragraph: round three's design (``round3``: depth, none / 2DRot / 3DRot at
    round one's size with p = 0.5) and its bounds, round two's arms that separate exactness from coverage
    (``round2``), and the detection task (``det``)."""
    r3, r2, dt = _task(round3, "depth"), _task(round2, "depth"), _task(det, "det")
    c = next(r["config"] for r in r3 if r["config"]["arm"] == "3drot")
    held = all(ok for *_, ok in bounds(r3))
    f = _mean_delta
    text = (
        f"`python -m experiments.synthetic_3drot --plan round3` renders indoor rooms with an exact numpy ray "
        f"caster (NYU-scaled K), checks that 3DRot of a render *is* the render from the rotated camera (depth "
        f"median error 0.4 %, cuboids exact to 1e-15; 2DRot: 5.8 %), and trains a tiny U-Net for depth "
        f"({c['width']} × {c['height']} images, {c['iters']} iterations of {c['batch']}) at camera tilts of ±2°, "
        f"testing at ±2°, ±10° and ±15°. With yaw, pitch and roll drawn from ±{c['aug']:g}° on "
        f"{100 * c['p']:.0f} % of the samples, over {_seeds(r3, 'depth', '3drot', 'none', '10')} (mean paired "
        f"change of abs_rel, 95 % t-interval), 3DRot changes abs_rel at ±10° by {f(r3, '3drot', 'none', '10')} "
        f"against no augmentation and by {f(r3, '3drot', '2drot', '10')} against the paper's 2DRot, and by "
        f"{f(r3, '3drot', 'none', '2')} at the training poses. "
        + (f"The issue's bounds (≤ −10 %, ≤ −7 %, ≤ +5 %) hold on the mean{_spanned(r3)}. {ROUND3_SEEDS_NOTE}"
           if held else
           "Of the issue's bounds on the mean, " + "; ".join(
               f"{d.replace('3DRot ', '')} ≤ {100 * bd:+.0f} % {'holds' if ok else f'is missed ({100 * m:+.1f} %)'}"
               for d, bd, m, ok in bounds(r3)) + "; CI asserts those that hold. "))
    if r2:
        text += (
            f"Round two's smaller runs ({r2[0]['config']['width']} × {r2[0]['config']['height']}) test the thesis "
            f"itself: at ±10° 3DRot changes abs_rel by {f(r2, '3drot', '3drot_approx', '10')} against the same "
            f"warps without the depth-value update and by {f(r2, '3drot', '2drot_shift', '10')} against 2DRot plus "
            f"the pitch's image shift (neither decided), while true renders at 3DRot's poses change it by "
            f"{f(r2, 'oracle', '3drot', '10')} against 3DRot; so these runs do not show that exactness, rather "
            f"than coverage, is what helps. ")
    if dt:
        text += (
            f"Detection (3 boxes a room, a CenterNet-style network, AP3D over `camrot.metrics`' 3D IoU "
            f"thresholds, {_seeds(dt, 'det', '3drot', 'none', '10')}): 3DRot changes AP3D at ±10° by "
            f"{f(dt, '3drot', 'none', '10', 'det')} against none and by {f(dt, '3drot', '2drot', '10', 'det')} "
            f"against 2DRot, and by {f(dt, '3drot', 'none', '2', 'det')} at ±2° (higher is better). ")
    return text + ("A tiny model on clean synthetic rooms, on a CPU budget: not the size of any gain on real data. "
                   "Set-up, every arm, confidence intervals, the runtimes and what the experiment does not show: "
                   "[docs/experiments.md](docs/experiments.md).")


def summary(runs: list[dict]) -> str:
    """All tables of all tasks present, as markdown."""
    parts = []
    for task in ("depth", "box", "det"):
        if _task(runs, task):
            parts += [f"### {task}", "", table(runs, task), "",
                      "Paired change against the base, mean over seeds with the 95 % t-interval and the number of "
                      "seeds; **bold**: the interval excludes 0 (decided).", "", ci_table(runs, task), "",
                      "Per-seed paired changes (%):", "", delta_table(runs, task), ""]
    if _task(runs, "depth"):
        parts += ["Bounds of the issue (mean paired abs_rel change):", ""]
        parts += [f"- {d}: {100 * m:+.1f} % (bound {100 * bd:+.0f} %): {'holds' if ok else 'DOES NOT HOLD'}"
                  for d, bd, m, ok in bounds(runs)]
        parts += ["", "Environments of the runs:", "", environments(runs), "",
                  "Cost of the runs:", "", runtime_table(_task(runs, "depth")), ""]
    return "\n".join(parts)


def update_docs(runs: list[dict], doc: Path, readme: Path | None = None, round3: list[dict] | None = None,
                det: list[dict] | None = None) -> None:
    """Rewrite the generated parts: ``doc`` between ``<!-- results:start -->`` and ``<!-- results:end -->``
    (``runs``: round two), between ``<!-- round3:start -->`` and ``<!-- round3:end -->`` (``round3`` and
    ``det``), and the README's paragraph between ``<!-- experiment:start -->`` and ``<!-- experiment:end -->``."""
    def put(path: Path, start: str, end: str, text: str) -> None:
        s = path.read_text()
        i, j = s.index(start) + len(start), s.index(end)
        path.write_text(s[:i] + "\n" + text + "\n" + s[j:])

    if round3 is not None:
        put(doc, "<!-- round3:start -->", "<!-- round3:end -->", summary(round3 + (det or [])))

    put(doc, "<!-- results:start -->", "<!-- results:end -->", summary(runs))
    if readme is not None and round3 is not None:
        text = textwrap.fill(readme_paragraph3(round3, runs, det or []), 105, break_long_words=False,
                             break_on_hyphens=False)
        put(readme, "<!-- experiment:start -->", "<!-- experiment:end -->", text)
    elif readme is not None:
        text = textwrap.fill(readme_paragraph(runs), 105, break_long_words=False, break_on_hyphens=False)
        put(readme, "<!-- experiment:start -->", "<!-- experiment:end -->", text)
