"""Tables for the terminal (rich) from a results document, and `fleetcal report`."""

from __future__ import annotations

import io
import json
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.metrics import ci_text
from fleetcal.experiments.results_check import check_results
from fleetcal.experiments.summary import GroupSummary, Stat, summarize


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def _ms(s: Stat, digits: int = 3) -> str:
    if s.n == 0:
        return "-"
    return f"{s.mean:.{digits}f} ± {s.std:.{digits}f}"


def _mean(s: Stat, digits: int = 3) -> str:
    return "-" if s.n == 0 else f"{s.mean:.{digits}f}"


def _ci(s: Stat, digits: int = 3) -> str:
    return ci_text(s.lo, s.hi, s.n, digits)


RESULT_COLUMNS = (
    "calibrator",
    "robot",
    "initial",
    "final",
    "final 95% CI",
    "CRB",
    "final/CRB",
    "extrap.",
    "extrap. CRB",
    "iters to <1mm",
    "ever <1mm",
    "ends <1mm",
    "E_T",
    "Var(E)",
    "rho",
    "ISO AP",
    "ISO RP",
    "update ms",
)
KEY_COLUMNS = 2  # calibrator and robot: in every part of a table split to fit the terminal


def results_table(
    doc: dict,
    title: str | None = None,
    columns: Sequence[str] | None = None,
    groups: list[GroupSummary] | None = None,
) -> Table:
    """The run's table; columns: which of RESULT_COLUMNS past the key ones (default all);
    groups: summarize(doc) where the caller has it (it bootstraps every statistic)."""
    sc = doc["scenario"]
    t = Table(
        title=title
        or f"{sc['name']}: {_count(sc['episodes'], 'episode')} x "
        f"{_count(sc['iterations'], 'iteration')} (E_rms in mm on held-out validation poses)"
    )
    shown = [*RESULT_COLUMNS[:KEY_COLUMNS], *(columns or RESULT_COLUMNS[KEY_COLUMNS:])]
    for col in shown:
        t.add_column(col, justify="left" if col in ("calibrator", "robot") else "right")
    groups = by_robot(summarize(doc) if groups is None else groups)
    best_final = {}
    for g in groups:
        best_final[g.robot] = min(best_final.get(g.robot, float("inf")), g.final.mean)
    for i, g in enumerate(groups):
        if i and g.robot != groups[i - 1].robot and len(best_final) > 1:
            t.add_section()
        final = _ms(g.final)
        if g.final.mean == best_final[g.robot]:
            final = f"[bold green]{final}[/]"
        sub = "-" if g.sub_mm_iterations.n == 0 else f"{g.sub_mm_iterations.mean:.1f}"
        cells = (
            g.calibrator,
            g.robot,
            _ms(g.initial),
            final,
            _ci(g.final),
            _mean(g.crb, 4),
            "-" if g.crb.n == 0 or g.crb.mean <= 0 else f"{g.final.mean / g.crb.mean:.1f}",
            _ms(g.extrapolation),
            _mean(g.crb_extrapolation, 4),
            sub,
            f"{g.sub_mm_reached:.0%}",
            f"{g.sub_mm_final:.0%}",
            _ms(g.e_t),
            f"{g.var_e.mean:.4f}",
            f"{g.rho.mean:.3f}",
            _ms(g.iso_ap),
            _ms(g.iso_rp),
            f"{g.update_ms.mean:.2f}",
        )
        row = dict(zip(RESULT_COLUMNS, cells, strict=True))
        t.add_row(*(row[c] for c in shown))
    return t


def fitting_tables(doc: dict, width: int, groups: list[GroupSummary] | None = None) -> list[Table]:
    """The results table, or, where it is wider than `width`, its columns in parts that each
    fit (each part repeats calibrator and robot): rich would otherwise cut every cell."""
    groups = summarize(doc) if groups is None else groups

    def natural(table: Table) -> int:
        return Console(file=io.StringIO(), width=10_000).measure(table).maximum

    full = results_table(doc, groups=groups)
    if natural(full) <= width:
        return [full]
    parts: list[list[str]] = [[]]
    for col in RESULT_COLUMNS[KEY_COLUMNS:]:
        trial = [*parts[-1], col]
        if parts[-1] and natural(results_table(doc, columns=trial, groups=groups)) > width:
            parts.append([col])
        else:
            parts[-1] = trial
    rest = [results_table(doc, "(continued)", p, groups) for p in parts[1:]]
    return [results_table(doc, columns=parts[0], groups=groups), *rest]


def by_robot(groups: list[GroupSummary]) -> list[GroupSummary]:
    """Rows of one robot together (calibrators in run order), robots in cell order."""
    robots = list(dict.fromkeys(g.robot for g in groups))
    return sorted(groups, key=lambda g: robots.index(g.robot))


def _recovery(r: dict) -> str:
    if r["n"] == 0:
        return "-"
    if r["mean"] == 0 and r["std"] == 0:
        return "0 (at once)"
    return f"{r['mean']:.1f} ± {r['std']:.1f}"


def disturbance_table(groups: list[GroupSummary]) -> Table | None:
    if not any(g.disturbances for g in groups):
        return None
    t = Table(
        title="Disturbances: worst E_rms after onset; recovered = back under the "
        "pre-disturbance level + 0.05 mm before the episode ends; iterations to recover "
        "counted from the disturbance's end (a step change: its onset), over those that "
        "recovered"
    )
    for col in (
        "calibrator",
        "robot",
        "disturbance",
        "at",
        "worst mm",
        "recovered",
        "iters to recover",
    ):
        t.add_column(
            col, justify="left" if col in ("calibrator", "robot", "disturbance") else "right"
        )
    groups = by_robot(groups)
    for i, g in enumerate(groups):
        if i and g.robot != groups[i - 1].robot:
            t.add_section()
        for d in g.disturbances:
            w, r = d["worst_mm"], d["recovery_iterations"]
            t.add_row(
                g.calibrator,
                g.robot,
                d["type"],
                str(d["start"]),
                f"{w['mean']:.3f} ± {w['std']:.3f}",
                _recovered(d["recovered_fraction"], w["n"]),
                _recovery(r),
            )
    return t


def _recovered(fraction: float, n: int) -> str:
    return f"{fraction:.0%} ({round(fraction * n)}/{n})"


def print_report(doc: dict, console: Console) -> None:
    groups = summarize(doc)
    for table in fitting_tables(doc, console.width, groups):
        console.print(table)
    dt = disturbance_table(groups)
    if dt is not None:
        console.print(dt)


def comparison_table(docs: list[tuple[str, dict]]) -> Table:
    """Final E_rms per calibrator/robot across several runs (one column per run)."""
    t = Table(title="Comparison of runs: final E_rms mm (mean ± std)")
    t.add_column("calibrator")
    t.add_column("robot")
    cells: dict[tuple[str, str], dict[str, str]] = {}
    for label, doc in docs:
        t.add_column(label, justify="right")
        for g in summarize(doc):
            cells.setdefault((g.calibrator, g.robot), {})[label] = _ms(g.final)
    for (cal, model), row in cells.items():
        t.add_row(cal, model, *[row.get(label, "-") for label, _ in docs])
    notes = []
    shapes = {label: _shape(doc) for label, doc in docs}
    if len(set(shapes.values())) > 1:  # each column is its own run's last iteration
        notes.append(
            "the runs differ: "
            + ", ".join(
                f"{label} {it} iterations x {ep} episodes" for label, (it, ep) in shapes.items()
            )
        )
    unlike = _unlike_rows(docs)
    if unlike:  # one name, two calibrators: the row lines up what is not the same thing
        notes.append(
            f"row(s) {unlike} are not the same calibrator in every run (kind or options, a "
            "checkpoint, differ)"
        )
    if notes:
        t.caption = "; ".join(notes)
    return t


def _unlike_rows(docs: list[tuple[str, dict]]) -> list[str]:
    """Calibrator names whose entry (kind, options) differs between the runs."""
    seen: dict[str, set[str]] = {}
    for _, doc in docs:
        for entry in doc.get("calibrators", []):
            if isinstance(entry, dict) and "name" in entry:
                what = json.dumps({k: entry.get(k) for k in ("kind", "options")}, sort_keys=True)
                seen.setdefault(entry["name"], set()).add(what)
    return sorted(name for name, whats in seen.items() if len(whats) > 1)


def _shape(doc: dict) -> tuple[int, int]:
    """(iterations, episodes) of a run: what its final E_rms is over."""
    episodes = {ep["episode"] for ep in doc["episodes"]}
    return int(doc["scenario"]["iterations"]), len(episodes)


def _what_is_here(folder: Path) -> str:
    """What a folder without results.json holds instead, and what to run on it."""
    from fleetcal.experiments.run_journal import JOURNAL_FILE
    from fleetcal.experiments.suite import RESULTS_FILE as SUITE_FILE
    from fleetcal.experiments.suite import TABLE_FILE

    if (folder / SUITE_FILE).is_file():
        return f"it holds a suite's {SUITE_FILE}: its table is {TABLE_FILE} beside it"
    if (folder / JOURNAL_FILE).is_file():
        return (
            f"a run stopped before its end left {JOURNAL_FILE}: finish it with `fleetcal run "
            "... --resume` and the same --out"
        )
    return "run `fleetcal run` first"


def load_results(run_dir: Path) -> dict:
    path = run_dir / "results.json" if run_dir.is_dir() else run_dir
    if path.is_dir():
        raise ConfigError(path, "", "is a folder, not a results file")
    if not Path(run_dir).exists():
        raise ConfigError(run_dir, "", "no such folder or file (give a run's --out folder)")
    if not path.is_file():
        raise ConfigError(path, "", f"no results.json here ({_what_is_here(path.parent)})")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ConfigError(path, "", f"not valid JSON: {exc.msg}", exc.lineno) from None
    except UnicodeDecodeError:
        raise ConfigError(path, "", "not a results file (not UTF-8 text)") from None
    except OSError as exc:
        raise ConfigError(path, "", f"cannot read it: {exc.strerror or exc}") from None
    if not isinstance(doc, dict) or not str(doc.get("schema", "")).startswith("fleetcal.results/"):
        raise ConfigError(path, "schema", "not a fleetcal results file")
    check_results(doc, path)
    with damaged_results(path):  # the tables read every field a report needs
        groups = summarize(doc)
        results_table(doc, groups=groups)
        disturbance_table(groups)
    return doc


@contextmanager
def damaged_results(path: Path) -> Iterator[None]:
    """A results document missing a field or holding a wrong value: one line naming it."""
    try:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # means of empty traces
            yield
    except KeyError as exc:
        raise ConfigError(path, str(exc.args[0]), "missing (not a complete results file)") from None
    except (TypeError, ValueError, IndexError, AttributeError) as exc:
        raise ConfigError(path, "", f"not a complete results file ({exc})") from None
