"""PNG plots of a results document: convergence, disturbance response, final distribution."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def _traces(doc: dict) -> dict[tuple[str, str], np.ndarray]:
    out: dict[tuple[str, str], list] = defaultdict(list)
    for ep in doc["episodes"]:
        for rb in ep["robots"]:
            out[(ep["calibrator"], rb["model"])].append(rb["trace_mm"])
    return {k: np.asarray(v, float) for k, v in out.items()}


def convergence(doc: dict, path: Path) -> Path:
    traces = _traces(doc)
    models = sorted({m for _, m in traces})
    fig, axes = plt.subplots(1, len(models), figsize=(6 * len(models), 4.2), squeeze=False)
    for ax, model in zip(axes[0], models, strict=True):
        for (cal, m), t in traces.items():
            if m != model:
                continue
            k = np.arange(t.shape[1])
            mean = t.mean(axis=0)
            lo, hi = np.percentile(t, [2.5, 97.5], axis=0)
            ax.plot(k, mean, label=cal)
            ax.fill_between(k, lo, hi, alpha=0.2)
        ax.axhline(1.0, color="grey", ls="--", lw=0.8)
        for d in doc["scenario"].get("disturbances", []):
            ax.axvline(d["start"] + 1, color="red", ls=":", lw=0.8)
        ax.set_yscale("log")
        ax.set_xlabel("iteration")
        ax.set_ylabel("E_rms on validation poses [mm]")
        ax.set_title(f"{doc['scenario']['name']} - {model} (mean, 95% band)")
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def disturbance_windows(doc: dict, path: Path, before: int = 5, after: int = 20) -> Path | None:
    dists = doc["scenario"].get("disturbances", [])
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
    fig, ax = plt.subplots(figsize=(max(5, 1.4 * len(labels)), 4))
    ax.boxplot(data, tick_labels=labels, showmeans=True)
    ax.set_yscale("log")
    ax.set_ylabel("final E_rms [mm]")
    ax.set_title(f"{doc['scenario']['name']}: final error over episodes")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_all(doc: dict, out_dir: Path) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [
        convergence(doc, out_dir / "convergence.png"),
        disturbance_windows(doc, out_dir / "disturbances.png"),
        final_distribution(doc, out_dir / "final_error.png"),
    ]
    return [p for p in paths if p is not None]
