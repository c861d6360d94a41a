"""What the tables and plots say, on synthetic results documents (pure, fast)."""

import io

import matplotlib.figure
import pytest
from rich.console import Console

from fleetcal.experiments import plots
from fleetcal.experiments.report import (
    RESULT_COLUMNS,
    disturbance_table,
    fitting_tables,
    results_table,
)
from fleetcal.experiments.summary import summarize


def _doc(traces_by_arm: dict[str, tuple[str, list[list[float]]]], disturbances=()) -> dict:
    """traces_by_arm: arm id -> (model, one trace per episode); one calibrator 'lm'."""
    n_eps = len(next(iter(traces_by_arm.values()))[1])
    k = len(next(iter(traces_by_arm.values()))[1][0]) - 1
    episodes = []
    for ep in range(n_eps):
        robots = [
            {
                "id": arm,
                "model": model,
                "trace_mm": traces[ep],
                "iso_ap_mm": [0.1] * 5,
                "iso_rp_mm": [0.1] * 5,
                "update_ms_mean": 1.0,
            }
            for arm, (model, traces) in traces_by_arm.items()
        ]
        episodes.append({"calibrator": "lm", "episode": ep, "robots": robots})
    scenario = {"name": "synthetic", "episodes": n_eps, "iterations": k}
    return {"scenario": {**scenario, "disturbances": list(disturbances)}, "episodes": episodes}


def test_ever_and_ends_below_one_mm_differ_when_a_run_drifts_back():
    dips_then_drifts = [3.0, 0.8, 0.9, 1.4]
    stays = [3.0, 0.8, 0.5, 0.4]
    (g,) = summarize(_doc({"r0": ("ur5", [dips_then_drifts, stays])}))
    assert g.sub_mm_reached == 1.0
    assert g.sub_mm_final == 0.5
    t = results_table(_doc({"r0": ("ur5", [dips_then_drifts, stays])}))
    headers = [c.header for c in t.columns]
    assert "ever <1mm" in headers and "ends <1mm" in headers
    row = {c.header: next(iter(c.cells)) for c in t.columns}
    assert row["ever <1mm"] == "100%" and row["ends <1mm"] == "50%"


def test_two_arms_of_one_model_get_a_row_each_grouped_by_arm():
    doc = _doc(
        {
            "ur5_a": ("ur5", [[3.0, 0.5]]),
            "irb": ("irb120", [[3.0, 0.6]]),
            "ur5_b": ("ur5", [[3.0, 0.7]]),
        }
    )
    labels = [g.robot for g in summarize(doc)]
    assert labels == ["ur5_a (ur5)", "irb120", "ur5_b (ur5)"]
    finals = {g.robot: g.final.mean for g in summarize(doc)}
    assert finals == pytest.approx({"ur5_a (ur5)": 0.5, "irb120": 0.6, "ur5_b (ur5)": 0.7})


def test_recovery_columns_read_together():
    # payload step at iteration 1: one arm recovers at once, one never does
    doc = _doc(
        {"a": ("ur5", [[1.0, 0.2, 0.22, 0.2, 0.2]]), "b": ("ur5", [[1.0, 0.2, 0.9, 0.9, 0.9]])},
        disturbances=[{"type": "payload_change", "start": 1, "robots": "all"}],
    )
    t = disturbance_table(summarize(doc))
    cols = {c.header: list(c.cells) for c in t.columns}
    assert cols["recovered"] == ["100% (1/1)", "0% (0/1)"]
    assert cols["iters to recover"] == ["0 (at once)", "-"]


@pytest.fixture
def saved_figures(monkeypatch):
    figs = []
    monkeypatch.setattr(
        matplotlib.figure.Figure, "savefig", lambda self, *a, **k: figs.append(self)
    )
    return figs


def test_final_error_plot_has_x_label_legend_and_mm_ticks(saved_figures, tmp_path):
    doc = _doc({"r0": ("ur5", [[3.0, 0.12], [3.0, 0.3], [3.0, 0.2]])})
    plots.final_distribution(doc, tmp_path / "f.png")
    (ax,) = saved_figures[0].axes
    assert ax.get_xlabel()
    assert [t.get_text() for t in ax.get_legend().get_texts()][:2] == ["mean", "median"]
    saved_figures[0].canvas.draw()
    ticks = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
    assert "0.2" in ticks and not any("10^" in t or "$" in t for t in ticks), ticks


@pytest.mark.parametrize("episodes,band", [(3, "band from 3 seeds"), (12, None)])
def test_convergence_plot_labels_the_1mm_line_and_small_bands(
    saved_figures, tmp_path, episodes, band
):
    doc = _doc({"r0": ("ur5", [[3.0, 1.5, 0.5]] * episodes)})
    plots.convergence(doc, tmp_path / "c.png")
    legend = saved_figures[0].axes[0].get_legend()
    assert "1 mm" in [t.get_text() for t in legend.get_texts()]
    title = legend.get_title().get_text()
    assert (title == band) if band else not title


def test_a_table_wider_than_the_terminal_comes_in_parts_that_fit():
    doc = _doc({"r0": ("ur5", [[3.0, 0.8, 0.5], [3.0, 0.7, 0.4]])})
    parts = fitting_tables(doc, 100)
    assert len(parts) > 1
    keys = ("calibrator", "robot")
    headers = [c.header for t in parts for c in t.columns if c.header not in keys]
    assert headers == list(RESULT_COLUMNS[2:])  # every column once, in order
    for t in parts:
        out = io.StringIO()
        Console(file=out, width=100).print(t)
        assert "…" not in out.getvalue()
    assert len(fitting_tables(doc, 400)) == 1
