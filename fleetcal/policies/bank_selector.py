"""The learned selector over the memory bank (`rl_bank`): data, checkpoint, calibrator.

Training worlds are the policy's regime draws (policies/regimes.py, cells of 1-4 arms of
both robots). Every arm runs the bank; at every update the features (memory_bank.BankScores,
no truth) and each member's validation error after the update are recorded. Because members
never see the choice, those errors are the exact cost of each choice, and the selector is
fitted to them (policies/selector_fit.py): a GRU over the episode's features, or an MLP over
one update's (selector_nets.py). Deployed, it reports the members blended under its softmax
(`mixture: 0`: the member of highest score). A blend of predictions is never worse than its
parts' weighted error and damps the one wrong pick that sets an episode's worst error; a
file fitted to the blend's own error (objective "blend", from the members' error products
recorded per update) is reported at its own softmax, an older one at DEFAULT_MIXTURE within
DEFAULT_MIXTURE_RADIUS_MM of its top member.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from fleetcal.cells.calibration_mdp import IterationContext
from fleetcal.cells.cell_sim import CellSimulation, MeasurementBatch
from fleetcal.cells.iteration_context import contexts_for
from fleetcal.cells.metrics import e_rms_mm
from fleetcal.cells.scenario_loader import LoadedScenario
from fleetcal.policies.base import CalibrationProblem, Calibrator
from fleetcal.policies.memory_bank import (
    FEATURE_DIM,
    MEMBER_NAMES,
    N_MEMBERS,
    NEIGHBOUR_COLUMNS,
    MemoryBankCalibrator,
    SelectorBank,
    neighbour_means,
)
from fleetcal.policies.options import check_options
from fleetcal.policies.policy_checkpoint import read_checkpoint
from fleetcal.policies.problem import problem_for
from fleetcal.policies.regimes import RegimeRanges, random_regime
from fleetcal.policies.selector_fit import SelectorConfig, expected_cost, fit
from fleetcal.policies.selector_nets import (
    MEMORIES,
    NumpyRecurrentSelector,
    NumpySelector,
    Standardiser,
    deployed_selector,
    selector_net,
)

#: /2: standardised, the estimates' parting; /3: the scores' jumps; /4: the tracker member;
#: /5: the batch's fit; /6: the net's memory ("mlp" or "gru") is stored
FORMAT = "fleetcal-bank-selector/6"
#: rl_bank's report: the members blended under the selector's softmax at this temperature
#: (0: its top member), over the members whose predictions of the batch lie within this
#: radius of the top member's. Chosen on the validation episodes: temperatures 0, 0.5, 1,
#: 2, 4, 8 and 30, then radii 0.05, 0.1 and 0.2 mm and none (selector card, "Reporting a
#: blend")
DEFAULT_MIXTURE = 2.0
DEFAULT_MIXTURE_RADIUS_MM = 0.2
#: a file fitted to the blend (objective "blend"): its own softmax, over every member
FITTED_BLEND_MIXTURE = 1.0
FITTED_BLEND_RADIUS_MM: float | None = None
EPISODE_OFFSET = 2_000_000  # training worlds: never a suite seed (900000+) or validation episode


def shipped_selector() -> Path:
    return Path(__file__).parent / "checkpoints" / "bank_selector.pt"


def bank_episode(
    loaded: LoadedScenario,
    episode: int,
    thermal: bool = True,
    gram: bool = False,
    robust_prior: bool = False,
) -> tuple[np.ndarray, ...]:
    """One episode of the bank on every arm: features (A, K, FEATURE_DIM) and each member's
    validation E_rms after each update (A, K, M); with `gram`, also the members' validation
    error products (A, K, M, M), mm^2: G_jk = mean over the poses of e_j . e_k, so that a
    blend w of the members has E_rms sqrt(w G w). The features are read as rl_bank reads
    them: scores before the members take the batch, the estimates' parting after."""
    sim = CellSimulation(loaded, episode)
    A, K = sim.n_arms, loaded.scenario.iterations
    cals = [SelectorBank(thermal=thermal, robust_prior=robust_prior) for _ in range(A)]
    for a, c in enumerate(cals):
        c.reset(problem_for(sim, a))
    X = np.zeros((A, K, FEATURE_DIM), np.float32)
    cost = np.zeros((A, K, N_MEMBERS))
    G = np.zeros((A, K, N_MEMBERS, N_MEMBERS), np.float32) if gram else None
    for k in range(K):
        out = sim.step()
        ctxs = contexts_for(sim, out)
        observe_bank_cell(cals, out.batches, ctxs)
        for a, c in enumerate(cals):
            c.update(out.batches[a], ctxs[a])
            X[a, k] = c.current_features(ctxs[a])
            payload = float(out.payload_declared_kg[a])
            pred = c.predict_members(sim.validation_q[a], payload)
            for j in range(N_MEMBERS):
                cost[a, k, j] = e_rms_mm(out.validation_truth[a], pred[j])
            if G is not None:
                e = (pred - out.validation_truth[a][None]) * 1e3  # (M, V, 3) mm
                G[a, k] = np.einsum("jvc,kvc->jk", e, e) / e.shape[1]
    return (X, cost) if G is None else (X, cost, G)


def observe_bank_cell(
    cals: list[Any], batches: list[list[MeasurementBatch]], contexts: list[IterationContext]
) -> None:
    """Score every bank arm of the cell on this iteration, then hand each the mean of its
    neighbours' relative scores (as a real cell would over its telemetry)."""
    banks = [(a, c) for a, c in enumerate(cals) if isinstance(c, MemoryBankCalibrator)]
    for a, c in banks:
        c.score(batches[a], contexts[a])
    means = neighbour_means([c.scores.relative() for _, c in banks])
    for (_, c), m in zip(banks, means, strict=True):
        c.neighbours = m


def _regime_job(job: tuple[int, int, RegimeRanges, bool, bool, bool]) -> tuple[np.ndarray, ...]:
    n_arms, episode, ranges, thermal, gram, robust = job
    return bank_episode(random_regime(n_arms, episode, ranges), episode, thermal, gram, robust)


def collect(cfg: SelectorConfig, log: Callable[[str], None] = print) -> list[tuple]:
    """cfg.episodes regime worlds (1-4 arms, drawn from cfg.seed) in cfg.workers processes."""
    rng = np.random.default_rng(cfg.seed)
    ranges = RegimeRanges.from_dict(cfg.world_regimes())
    jobs = [
        (
            int(rng.integers(1, 5)),
            EPISODE_OFFSET + cfg.seed * 100_000 + i,
            ranges,
            cfg.thermal,
            cfg.objective == "blend",
            cfg.robust_prior,
        )
        for i in range(cfg.episodes)
    ]
    t0 = time.perf_counter()
    if cfg.workers <= 1:
        out = [_regime_job(j) for j in jobs]
    else:
        with get_context("spawn").Pool(cfg.workers) as pool:
            out = pool.map(_regime_job, jobs, chunksize=1)
    rows = sum(d[0].shape[0] * d[0].shape[1] for d in out)
    wall = time.perf_counter() - t0
    log(f"bank selector: {len(jobs)} episodes, {rows} arm-updates in {wall:.0f} s")
    return out


def save_selector(
    net: nn.Module, standardiser: Standardiser, path: Path, metadata: dict[str, Any]
) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().float().clone() for k, v in net.state_dict().items()}
    torch.save(
        {
            "format": FORMAT,
            "feature_dim": FEATURE_DIM,
            "members": list(MEMBER_NAMES),
            "memory": "mlp" if isinstance(net, nn.Sequential) else "gru",
            "state": state,
            "feature_mean": torch.from_numpy(standardiser.mean),
            "feature_std": torch.from_numpy(standardiser.std),
            "metadata": metadata,
        },
        path,
    )
    return path


def read_selector(path: Path) -> dict[str, Any]:
    """A selector file's saved dict, checked against this fleetcal's features and members;
    errors name the file and what does not match."""
    data = read_checkpoint(path, FORMAT, "bank selector", "fleetcal train-bank")
    if data["feature_dim"] != FEATURE_DIM or tuple(data["members"]) != MEMBER_NAMES:
        raise ValueError(
            f"{path}: trained for {data['feature_dim']} features and members "
            f"{data['members']}; this fleetcal has {FEATURE_DIM} and {list(MEMBER_NAMES)} "
            "(retrain it)"
        )
    if data["memory"] not in MEMORIES:
        raise ValueError(f"{path}: memory {data['memory']!r}, expected one of {list(MEMORIES)}")
    return data


Selector = NumpySelector | NumpyRecurrentSelector


def load_selector(path: Path) -> tuple[Selector, dict[str, Any]]:
    """The deployed selector (reset, ready for an episode) and its metadata."""
    data = read_selector(path)
    st = standardiser_of(data)
    return deployed_selector(data["memory"], data["state"], st), dict(data["metadata"])


def standardiser_of(data: dict[str, Any]) -> Standardiser:
    """A read selector file's input standardiser."""
    return Standardiser(data["feature_mean"].numpy(), data["feature_std"].numpy())


def without_neighbours(data: list[tuple]) -> list[tuple]:
    """The collected episodes with the neighbours' block at zero, as a single arm reads it:
    the members never see it, so one collection serves both fits."""
    out = []
    for X, *rest in data:
        X = X.copy()
        X[..., NEIGHBOUR_COLUMNS] = 0.0
        out.append((X, *rest))
    return out


def train_selector(out: Path, cfg: SelectorConfig, log: Callable[[str], None] = print) -> dict:
    """Collect, fit and write the selector; returns its metadata."""
    t0 = time.perf_counter()
    data = collect(cfg, log)
    if not cfg.neighbours:
        data = without_neighbours(data)
    net, standardiser, costs = fit(data, cfg)
    meta = {
        "config": {**cfg.__dict__, "epochs": cfg.fit_epochs()},
        "world_regimes": cfg.world_regimes(),
        "restart_costs": costs,
        "final_loss": min(costs),
        "rows": int(sum(d[0].shape[0] * d[0].shape[1] for d in data)),
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    save_selector(net, standardiser, out, meta)
    log(
        f"bank selector: {_objective_name(cfg)} {min(costs):.4f} on the training set "
        f"(restarts: {', '.join(f'{c:.4f}' for c in costs)}); wrote {out}"
    )
    return meta


def _objective_name(cfg: SelectorConfig) -> str:
    """What the fit's cost measures, as its log line says it."""
    if cfg.objective == "blend":
        return "blend's relative error"
    return "expected relative cost"


def softmax(z: np.ndarray) -> np.ndarray:
    e = np.exp(z - z.max())
    return e / e.sum()


def blend_weights(
    logits: np.ndarray,
    temperature: float,
    predictions: np.ndarray | None,
    radius_mm: float | None,
) -> np.ndarray:
    """The selector's softmax at `temperature`, over the members whose predictions of this
    batch (M, n, 3; None without points) lie within `radius_mm` RMS of its top member's
    (None: over every member): a member a bad batch has thrown far gets no weight, however
    small its score's share."""
    w = softmax(logits / temperature)
    if predictions is None or radius_mm is None:
        return w
    top = int(np.argmax(logits))
    d = np.sqrt(np.mean(np.sum((predictions - predictions[top]) ** 2, axis=2), axis=1))
    w = np.where(d <= radius_mm * 1e-3, w, 0.0)
    return w / w.sum()


_CACHE: dict[Path, tuple[Selector, dict[str, Any]]] = {}


class BankSelectorCalibrator(SelectorBank):
    """`rl_bank`: the bank with the tracker and the refit, reporting the blend of members
    under the learned selector's softmax (or, at `mixture: 0`, the member it ranks first)."""

    name = "rl_bank"

    def __init__(
        self,
        checkpoint: str | None = None,
        fault_shield: bool = True,
        thermal: bool | None = None,
        mixture: float | None = None,
        mixture_radius_mm: float | None = None,
        robust_prior: bool | None = None,
    ) -> None:
        opts = {
            "checkpoint": checkpoint,
            "fault_shield": fault_shield,
            "thermal": thermal,
            "robust_prior": robust_prior,
            "mixture": mixture,
            "mixture_radius_mm": mixture_radius_mm,
        }
        check_options("rl_bank", opts)
        self.fault_shield = fault_shield
        path = (Path(checkpoint) if checkpoint else shipped_selector()).resolve()
        if path not in _CACHE:
            _CACHE[path] = load_selector(path)
        shared, self.metadata = _CACHE[path]
        # Default: the bank the file was trained on (files before version 10 were trained
        # without thermal compensation).
        config = self.metadata.get("config", {})  # how the file was trained
        trained = bool(config.get("thermal", False))
        self.thermal = trained if thermal is None else thermal
        robust_trained = bool(config.get("robust_prior", False))
        self.robust_prior = robust_trained if robust_prior is None else robust_prior
        # A file fitted to the blend's error (objective "blend") is deployed at its own
        # softmax over every member; one fitted to the expected cost of one member at
        # DEFAULT_MIXTURE within DEFAULT_MIXTURE_RADIUS_MM (both chosen on validation).
        blend_fitted = config.get("objective") == "blend"
        default = FITTED_BLEND_MIXTURE if blend_fitted else DEFAULT_MIXTURE
        self.mixture = default if mixture is None else float(mixture)
        radius = FITTED_BLEND_RADIUS_MM if blend_fitted else DEFAULT_MIXTURE_RADIUS_MM
        self.mixture_radius_mm = radius if mixture_radius_mm is None else float(mixture_radius_mm)
        self.selector = copy.copy(shared)  # the weights shared, the GRU state this arm's own
        # A file fitted without the neighbours' block reads it as zero, as it was trained.
        self.use_neighbours = bool(config.get("neighbours", True))

    def reset(self, problem: CalibrationProblem) -> np.ndarray:
        self.neighbours: np.ndarray | None = None
        self.selector.reset()
        return super().reset(problem)

    def observe_cell(
        self,
        cell: list[Calibrator],
        batches: list[list[MeasurementBatch]],
        contexts: list[IterationContext],
    ) -> None:
        observe_bank_cell(cell, batches, contexts)

    def choose(self, ctx: IterationContext) -> int:
        """Called once the members have taken the batch (MemoryBankCalibrator.update). The
        selector steps on every update (its memory); while the offset refit's fault trigger
        holds (offset_refit.SHIELD), that member is reported instead."""
        if not self.use_neighbours:
            self.neighbours = None
        self.features = self.current_features(ctx)
        logits = np.asarray(self.selector.step(self.features), float)
        if self.shielded():
            self.weights = None
            return self.refit_member
        top = int(np.argmax(logits))
        self.weights = None
        if self.mixture > 0:
            self.weights = blend_weights(
                logits, self.mixture, self.batch_predictions, self.mixture_radius_mm
            )
        return top

    def update(
        self, batches: list[MeasurementBatch], context: IterationContext | None = None
    ) -> np.ndarray:
        x = super().update(batches, context)
        self.neighbours = None  # the next iteration's come with its observe_cell
        return x


__all__ = [
    "BankSelectorCalibrator",
    "NumpyRecurrentSelector",
    "NumpySelector",
    "Selector",
    "SelectorConfig",
    "Standardiser",
    "bank_episode",
    "collect",
    "expected_cost",
    "fit",
    "load_selector",
    "read_selector",
    "save_selector",
    "selector_net",
    "shipped_selector",
    "train_selector",
]
