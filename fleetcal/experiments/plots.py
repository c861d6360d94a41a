"""PNG plots of a results document: convergence, disturbance response, final distribution."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from fleetcal.experiments.plot_names import PLOT_FILES

#: Errors span 0.05 to 10 mm: ticks at 1, 2, 3 and 5 per decade, written as plain millimetres.
_MM = FuncFormatter(lambda v, _pos: f"{v:g}")


def _mm_log_axis(axis) -> None:
    axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 3.0, 5.0)))
    axis.set_major_formatter(_MM)
    axis.set_minor_formatter(NullFormatter())


def _traces(doc: dict) -> dict[tuple[str, str], np.ndarray]:
    out: dict[tuple[str, str], list] = defaultdict(list)
    for ep in doc["episodes"]:
        for rb in ep["robots"]:
            out[(ep["calibrator"], rb["model"])].append(rb["trace_mm"])
    return {k: np.asarray(v, float) for k, v in out.items()}


def convergence(doc: dict, path: Path) -> Path:
    traces = _traces(doc)
    models = sorted({m for _, m in traces})
    seeds = len({ep["episode"] for ep in doc["episodes"]})
    fig, axes = plt.subplots(1, len(models), figsize=(6 * len(models), 4.2), squeeze=False)
    for ax, model in zip(axes[0], models, strict=True):
        for (cal, m), t in traces.items():
            if m != model:
                continue
            k = np.arange(t.shape[1])
            mean = t.mean(axis=0)
            lo, hi = np.percentile(t, [2.5, 97.5], axis=0)
            (line,) = ax.plot(k, mean, label=cal)
            ax.fill_between(k, lo, hi, alpha=0.2, color=line.get_color())
        ax.axhline(1.0, color="grey", ls="--", lw=0.8, label="1 mm")
        for i, d in enumerate(doc["scenario"].get("disturbances", [])):
            label = "disturbance onset" if i == 0 else None
            ax.axvline(d["start"] + 1, color="red", ls=":", lw=0.8, label=label)
        ax.set_yscale("log")
        _mm_log_axis(ax.yaxis)
        ax.set_xlabel("iteration")
        ax.set_ylabel("E_rms on validation poses [mm]")
        ax.set_title(f"{doc['scenario']['name']} - {model} (mean, 2.5-97.5 % band)")
        band = f"band from {seeds} seeds" if seeds < 10 else None
        ax.legend(title=band, fontsize=8, title_fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def disturbance_windows(doc: dict, path: Path, before: int = 5, after: int = 20) -> Path | None:
    iterations = doc["scenario"]["iterations"]
    # a disturbance the run ended before (a shortened --iterations) has no window to show
    dists = [d for d in doc["scenario"].get("disturbances", []) if d["start"] < iterations]
    if not dists:
        return None
    traces = _traces(doc)
    fig, axes = plt.subplots(1, len(dists), figsize=(5 * len(dists), 4), squeeze=False)
    for ax, d in zip(axes[0], dists, strict=True):
        s = d["start"] + 1
        for (cal, model), t in traces.items():
            a, b = max(0, s - before), min(t.shape[1], s + max(d.get("duration", 0), 1) + after)
            ax.plot(np.arange(a, b) - s, t[:, a:b].mean(axis=0), label=f"{cal} ({model})")
        ax.axvline(0, color="red", ls=":")
        ax.set_title(f"{d['type']} at iteration {d['start']}")
        ax.set_xlabel("iterations from onset")
        ax.set_ylabel("mean E_rms [mm]")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def final_distribution(doc: dict, path: Path) -> Path:
    traces = _traces(doc)
    labels = [f"{c}\n{m}" for c, m in traces]
    data = [t[:, -1] for t in traces.values()]
    fig, ax = plt.subplots(figsize=(max(6, 1.4 * len(labels)), 4.2))
    ax.boxplot(
        data,
        tick_labels=labels,
        showmeans=True,
        meanprops={"marker": "^", "markerfacecolor": "C2", "markeredgecolor": "C2"},
        medianprops={"color": "C1"},
    )
    ax.set_yscale("log")
    _mm_log_axis(ax.yaxis)
    ax.set_ylabel("final E_rms on validation poses [mm]")
    ax.set_xlabel("calibrator, robot model")
    n = min(len(d) for d in data)
    ax.set_title(f"{doc['scenario']['name']}: final error, {n} episode(s) per box")
    ax.legend(
        handles=[
            Line2D([], [], marker="^", ls="", color="C2", label="mean"),
            Line2D([], [], color="C1", label="median"),
            Line2D([], [], color="black", lw=0.8, label="box: quartiles, whiskers: 1.5 IQR"),
        ],
        fontsize=8,
        loc="best",
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def remove_plots(out_dir: Path) -> list[Path]:
    """Delete the plots an earlier run left in out_dir (they would describe another run
    beside this one's results.json, and a run without disturbances writes no
    disturbances.png); returns what was removed. Only for a folder that held results."""
    gone = [out_dir / name for name in PLOT_FILES if (out_dir / name).is_file()]
    for p in gone:
        p.unlink()
    return gone


def write_all(doc: dict, out_dir: Path) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [
        convergence(doc, out_dir / PLOT_FILES[0]),
        disturbance_windows(doc, out_dir / PLOT_FILES[1]),
        final_distribution(doc, out_dir / PLOT_FILES[2]),
    ]
    return [p for p in paths if p is not None]
