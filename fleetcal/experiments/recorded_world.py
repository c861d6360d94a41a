"""One episode's world, simulated once and shown to every calibrator of a paired comparison.

The cell is open loop: no estimate reaches it (poses, truth, noise, collisions and sight
lines come from the seed alone), so every row of one seed sees the same iterations whether
it runs the simulation itself or reads a recording of it. The regime suite runs 27 rows on
each world, and `fleetcal run` and `fleetcal evaluate` several, so recording the world once
takes the simulation out of all but one of them. tests/experiments/test_recorded_world.py
checks every calibrator's episode is bitwise the same either way.

What a calibrator is given from the recording (batches, contexts, the sim's pose lists) is
shared between rows: calibrators must not write into their inputs (the same test would
catch one that did).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleetcal.cells.calibration_mdp import IterationContext
from fleetcal.cells.cell_sim import CellSimulation, IterationOutcome
from fleetcal.cells.information import information_limit, predicted_e_rms_m
from fleetcal.cells.iteration_context import contexts_for
from fleetcal.cells.scenario_loader import LoadedScenario


@dataclass(frozen=True)
class ClosingTruth:
    """What the closing scores compare each calibrator's predictions with, taken once the
    last iteration is over: true tool points at the extrapolation poses (per arm (V_a, 3)),
    the information limits of the pose program (A,) and the attained ISO 9283 positions
    (A, cycles, 5, 3)."""

    extrapolation: list[np.ndarray]
    crb_mm: np.ndarray
    crb_extrapolation_mm: np.ndarray
    iso_attained: np.ndarray


def information_limits(sim: CellSimulation, identifiable: list[np.ndarray], iterations: int):
    """Per arm: (CRB-predicted interpolation E_rms, extrapolation E_rms) in mm for every pose
    the program plans over the episode, with the tracker's covariance and the arm's scatter."""
    crb, crb_ext = np.zeros(sim.n_arms), np.zeros(sim.n_arms)
    for a in range(sim.n_arms):
        prog = sim.programs[a]
        qm = np.concatenate([prog.poses_for(k).q for k in range(iterations)])
        scatter = sim.truths[a].repeatability.sigma_m
        lim = information_limit(
            sim.arms[a], identifiable[a], qm, sim.validation_q[a], sim.tracker.spec, scatter
        )
        crb[a] = lim.predicted_e_rms_mm
        crb_ext[a] = (
            predicted_e_rms_m(sim.arms[a], identifiable[a], lim.covariance, sim.extrapolation_q[a])
            * 1e3
        )
    return crb, crb_ext


def closing_truth(
    sim: CellSimulation, identifiable: list[np.ndarray], iterations: int, iso_cycles: int
) -> ClosingTruth:
    """The closing truths of sim after its last iteration. Call once per simulation: the
    ISO cycles draw their scatter from the sim's own stream."""
    extrapolation = sim.extrapolation_truth()
    crb, crb_ext = information_limits(sim, identifiable, iterations)
    return ClosingTruth(extrapolation, crb, crb_ext, sim.iso_cycles(iso_cycles))


class RecordedWorld:
    """Episode `episode` of `loaded`, every iteration simulated at construction."""

    def __init__(self, loaded: LoadedScenario, episode: int, workspace: object = "auto") -> None:
        """workspace as in run_episode: "auto" lets the cell build its FCL world, None
        disables collision checks. A world that cannot be built raises here
        (UnbuildableWorldError), before any calibrator runs."""
        self.loaded = loaded
        self.episode = int(episode)
        self.sim = (
            CellSimulation(loaded, episode)
            if workspace == "auto"
            else CellSimulation(loaded, episode, workspace)  # type: ignore[arg-type]
        )
        self.outcomes: list[IterationOutcome] = []
        self.contexts: list[list[IterationContext]] = []
        for _ in range(loaded.scenario.iterations):
            out = self.sim.step()
            self.outcomes.append(out)
            self.contexts.append(contexts_for(self.sim, out))
        self._closing: tuple[list[np.ndarray], ClosingTruth] | None = None
        self.released = False

    def release(self) -> None:
        """Hand the twin's MuJoCo model to the next simulation of its layout (twin_model's
        spares): what rows read (outcomes, contexts, poses) stays, the model per world does
        not. The closing truths need the twin: closing() refuses a released world unless
        they were taken before."""
        self.sim.twin.release()
        self.released = True

    def closing(self, identifiable: list[np.ndarray]) -> ClosingTruth:
        """closing_truth of the recorded simulation, taken at the first call and shared."""
        if self._closing is None and self.released:
            raise RuntimeError(
                "this recorded world was released without its closing truths: record it again"
            )
        if self._closing is None:
            sc = self.loaded.scenario
            truth = closing_truth(self.sim, identifiable, sc.iterations, sc.validation.iso_cycles)
            self._closing = ([np.array(i) for i in identifiable], truth)
        seen, truth = self._closing
        if len(seen) != len(identifiable) or not all(
            np.array_equal(a, b) for a, b in zip(seen, identifiable, strict=False)
        ):
            raise ValueError("the closing truths were taken for other identifiable subsets")
        return truth
