"""One episode of one calibrator on every arm of a cell: the core loop of `fleetcal run`.

trace[0] is the error of the nominal model before any update; trace[k] the error after the
k-th update. Disturbance iteration s changes the truth seen at trace index s + 1.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from fleetcal.cells.cell_sim import CellSimulation, IterationOutcome
from fleetcal.cells.iteration_context import contexts_for
from fleetcal.cells.metrics import e_rms_mm, iso9283
from fleetcal.cells.scenario_loader import LoadedScenario
from fleetcal.cells.scenario_schema import CalibratorEntry, Scenario
from fleetcal.experiments.recorded_world import ClosingTruth, RecordedWorld, closing_truth
from fleetcal.policies.base import Calibrator
from fleetcal.policies.problem import problem_for
from fleetcal.policies.registry import make_calibrator


class EpisodeObserver(Protocol):
    """Watches an episode (telemetry) and may hold calibrators back (coordinator commands)."""

    def update_allowed(self, arm: int) -> bool: ...

    def after_iteration(
        self,
        k: int,
        sim: CellSimulation,
        out: IterationOutcome,
        residual_mm: np.ndarray,
        error_mm: np.ndarray,
    ) -> None: ...


@dataclass
class EpisodeResult:
    calibrator: str
    episode: int
    seed_entropy: int
    seed_spawn_key: list[int]
    robot_ids: list[str]
    trace_mm: np.ndarray  # (A, K + 1)
    residual_mm: np.ndarray  # (A, K) RMS of the delivered batch vs the pre-update estimate
    delivered: np.ndarray  # (A, K) points delivered
    skipped_collision: np.ndarray  # (A, K)
    lost_occlusion: np.ndarray  # (A, K)
    temperature_K: np.ndarray  # (A, K)
    update_ms: np.ndarray  # (A, K) wall time of the calibrator's update
    iso_ap_mm: np.ndarray  # (A, 5)
    iso_rp_mm: np.ndarray  # (A, 5)
    identifiable: list[int]
    final_x: np.ndarray  # (A, 39)
    # Final E_rms outside the measured region (validation.extrapolation_*), NaN without poses.
    extrapolation_mm: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # Validation E_rms the Cramer-Rao bound of the pose program predicts (cells.information).
    crb_mm: np.ndarray = field(default_factory=lambda: np.zeros(0))
    crb_extrapolation_mm: np.ndarray = field(default_factory=lambda: np.zeros(0))
    extra: dict = field(default_factory=dict)


def run_episode(
    loaded: LoadedScenario,
    entry: CalibratorEntry,
    episode: int,
    workspace: object = "auto",
    observer: EpisodeObserver | None = None,
    closing_scores: bool = True,
    world: RecordedWorld | None = None,
) -> EpisodeResult:
    """workspace: "auto" lets the cell build its FCL world; None disables collision checks.
    closing_scores=False leaves out the scores taken after the last iteration (extrapolation,
    ISO 9283, the information limits stay NaN), which the regime suite does not record; they
    change nothing before them, and cost a cheap row's episode about a third of its time.
    world: this episode already simulated (a RecordedWorld of this `loaded` object and
    episode; workspace is then its own): the calibrator reads the recording, bitwise what a
    live simulation would give it. An observer watches a live simulation only."""
    sc = loaded.scenario
    if world is not None:
        if observer is not None:
            raise ValueError("an observer watches a live simulation, not a recorded world")
        if world.loaded is not loaded:
            raise ValueError("the recorded world was simulated from another loaded scenario")
        if workspace != "auto":
            raise ValueError("a recorded world has its workspace: pass it to RecordedWorld")
        if world.episode != episode:  # (its iterations are this scenario's: same `loaded`)
            raise ValueError(
                f"the recorded world is episode {world.episode} of {len(world.outcomes)}"
                f" iterations, not episode {episode} of {sc.iterations}"
            )
        sim = world.sim
    elif workspace == "auto":
        sim = CellSimulation(loaded, episode)
    else:
        sim = CellSimulation(loaded, episode, workspace)
    A, K = sim.n_arms, sc.iterations
    problems = [problem_for(sim, a) for a in range(A)]
    cals = [make_calibrator(entry.kind, dict(entry.options), entry.name) for _ in range(A)]
    xs = [cal.reset(pb) for cal, pb in zip(cals, problems, strict=True)]
    # Calibrators that use their cell neighbours' statistics see the whole cell first.
    observe_cell = getattr(cals[0], "observe_cell", None)
    trace = np.zeros((A, K + 1))
    resid = np.full((A, K), np.nan)
    delivered = np.zeros((A, K), dtype=int)
    skipped = np.zeros((A, K), dtype=int)
    occl = np.zeros((A, K), dtype=int)
    temps = np.zeros((A, K))
    upd_ms = np.zeros((A, K))
    for k in range(K):
        if world is None:
            out = sim.step()
            ctxs = contexts_for(sim, out)
        else:
            out, ctxs = world.outcomes[k], world.contexts[k]
        if observe_cell is not None:
            observe_cell(cals, out.batches, ctxs)
        for a in range(A):
            payload = float(out.payload_declared_kg[a])  # what the controller knows
            if k == 0:  # later entries are the previous update's, scored at its end
                val_pred = cals[a].predict(sim.validation_q[a], payload)
                trace[a, 0] = e_rms_mm(out.validation_truth[a], val_pred)
            bs = out.batches[a]
            n = sum(len(b) for b in bs)
            if n:
                qs = np.concatenate([b.q for b in bs])
                ps = np.concatenate([b.points for b in bs])
                resid[a, k] = e_rms_mm(ps, cals[a].predict(qs, payload))
            t0 = time.perf_counter()
            if observer is None or observer.update_allowed(a):
                xs[a] = cals[a].update(bs, ctxs[a])
            upd_ms[a, k] = (time.perf_counter() - t0) * 1e3
            trace[a, k + 1] = e_rms_mm(
                out.validation_truth[a], cals[a].predict(sim.validation_q[a], payload)
            )
            delivered[a, k] = n
        skipped[:, k] = out.skipped_collision
        occl[:, k] = out.lost_occlusion
        temps[:, k] = out.temperature_K
        if observer is not None:
            observer.after_iteration(k, sim, out, resid[:, k], trace[:, k + 1])
    nan = np.full(A, np.nan)
    result = EpisodeResult(
        calibrator=entry.name,
        episode=episode,
        seed_entropy=int(sc.seed),
        seed_spawn_key=[int(v) for v in sim.seed.spawn_key],
        robot_ids=loaded.robot_ids,
        trace_mm=trace,
        residual_mm=resid,
        delivered=delivered,
        skipped_collision=skipped,
        lost_occlusion=occl,
        temperature_K=temps,
        update_ms=upd_ms,
        iso_ap_mm=np.full((A, 5), np.nan),
        iso_rp_mm=np.full((A, 5), np.nan),
        identifiable=[int(i) for i in problems[0].identifiable],
        final_x=np.stack(xs),
        extrapolation_mm=nan,
        crb_mm=nan.copy(),
        crb_extrapolation_mm=nan.copy(),
    )
    if closing_scores:
        identifiable = [pb.identifiable for pb in problems]
        truth = (
            closing_truth(sim, identifiable, K, sc.validation.iso_cycles)
            if world is None
            else world.closing(identifiable)
        )
        _closing_scores(result, truth, sim, cals, sc)
    return result


def _closing_scores(
    result: EpisodeResult,
    truth: ClosingTruth,
    sim: CellSimulation,
    cals: list[Calibrator],
    sc: Scenario,
) -> None:
    """Extrapolation E_rms, ISO 9283 AP/RP and the information limits, after the last
    iteration, into result: what `fleetcal run` reports beside the trace. Apart, so that a
    caller that keeps only the trace (the regime suite) need not pay for them."""
    A, K = sim.n_arms, sc.iterations
    ext_truth = truth.extrapolation
    ext = result.extrapolation_mm
    last_payload = sim.schedule.at(K - 1).payload_kg
    for a in range(A):
        if len(sim.extrapolation_q[a]):
            pred = cals[a].predict(sim.extrapolation_q[a], float(last_payload[a]))
            ext[a] = e_rms_mm(ext_truth[a], pred)
    result.crb_mm = truth.crb_mm.copy()
    result.crb_extrapolation_mm = truth.crb_extrapolation_mm.copy()
    attained = truth.iso_attained
    ap, rp = result.iso_ap_mm, result.iso_rp_mm
    for a in range(A):
        commanded = cals[a].predict(sim.iso_q[a], float(sim.schedule.at(K - 1).payload_kg[a]))
        ap[a], rp[a] = iso9283(attained[a], commanded)
