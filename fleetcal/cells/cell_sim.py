"""One work cell's simulation: disturbances -> true state -> MuJoCo truth -> tracker readings.

Knows nothing of calibrators or PettingZoo. Every random draw comes from generators spawned
from one SeedSequence per episode, and the number of draws per iteration never depends on what
a calibrator does, so every calibrator given the same seed faces the same world.
"""

from __future__ import annotations

import math
from functools import cached_property
from typing import Literal

import numpy as np

from fleetcal.cells.bending import bending_ids
from fleetcal.cells.cell_parts import (
    arm_region,
    registration_of,
    tracker_spec_of,
    twin_slots,
    unreachable,
)
from fleetcal.cells.disturbances import Conditions, DisturbanceSchedule
from fleetcal.cells.effects import FirstOrderTemperature
from fleetcal.cells.errors import ConfigError
from fleetcal.cells.extrapolation_poses import extrapolation_poses
from fleetcal.cells.front_pass import FrontArguments
from fleetcal.cells.iteration_outcome import IterationOutcome, MeasurementBatch, WorkspaceChecker
from fleetcal.cells.normal_pool import NormalPool
from fleetcal.cells.pose_kernels import gather_cyclic
from fleetcal.cells.poses import (
    PoseProgram,
    UnreachableRegionError,
    cyclic_table,
    iso_cube_targets,
    reach_targets,
    sample_in_region,
)
from fleetcal.cells.raw_draws import RawWords
from fleetcal.cells.reading_kernels import drawn_readings, seen_points
from fleetcal.cells.readings import SensorBank
from fleetcal.cells.robot import N_JOINTS
from fleetcal.cells.scenario_loader import LoadedScenario
from fleetcal.cells.seed_streams import seeded_generators
from fleetcal.cells.tracker import DelayLine, TrackerModel
from fleetcal.cells.truth import ArmTruth
from fleetcal.cells.truth_stack import TruthStack
from fleetcal.cells.twin_model import PAYLOAD_COM_M, TwinModel
from fleetcal.cells.unmodelled_kernels import encoder_angles

AMBIENT_TAU_S = 1800.0
AIR_KEY = 1_000_000  # the weather station's seed child (CellSimulation.__init__)
# New streams go at the end: spawned children are keyed by position, so the earlier streams
# (and every result drawn from them) stay as they were.
STREAMS = (
    "truth",
    "poses",
    "validation",
    "wear",
    "repeatability",
    "tracker",
    "iso",
    "unmodelled",
    "registration",
    "readings",
    "extrapolation",
)


def episode_seed(scenario_seed: int, episode: int, spawned: int = 0) -> np.random.SeedSequence:
    """Episode `episode`'s SeedSequence (`spawned`: the children already taken from it)."""
    return np.random.SeedSequence(
        entropy=scenario_seed, spawn_key=(episode,), n_children_spawned=spawned
    )


class CellSimulation:
    def __init__(
        self,
        loaded: LoadedScenario,
        episode: int,
        workspace: WorkspaceChecker | Literal["auto"] | None = "auto",
    ) -> None:
        """workspace: "auto" builds the cell's FCL world (collision_world.workspace_for), None
        checks nothing, or any WorkspaceChecker."""
        sc = loaded.scenario
        self.loaded = loaded
        self.arms = list(loaded.arms)
        if isinstance(workspace, str):
            if workspace != "auto":
                raise ValueError(f"workspace must be 'auto', None or a checker, got {workspace!r}")
            from fleetcal.cells.collision_world import workspace_for

            workspace = workspace_for(loaded)
        self.workspace = workspace
        self._seed_key = (sc.seed, int(episode))
        # The streams are the episode seed's children by position (default_rng of
        # seed.spawn(len(STREAMS))); the air's is its own child outside them, so drawing it
        # moves no other stream. seeded_generators: the same streams, hashed in one call.
        keys = [(int(episode), i) for i in range(len(STREAMS))] + [(int(episode), AIR_KEY)]
        *streams, self._air_rng = seeded_generators(sc.seed, keys)
        rngs = dict(zip(STREAMS, streams, strict=True))
        self.rng = rngs
        # Read ahead (raw_draws): nothing but the readings' kernel may draw from the
        # tracker's stream, as nothing but their pools from the NormalPool streams below.
        self._tracker_words = RawWords(rngs["tracker"])
        self.dt = sc.iteration_period_s
        self._truths = [
            ArmTruth.draw(rb, sc.errors, sc.effects, rngs["truth"], rngs["unmodelled"], sc.readings)
            for rb in loaded.robots
        ]
        self._stack_ahead = False  # the arrays hold state the objects do not have yet
        self._objects_seen = True  # the objects were looked at: the arrays read them again
        self.programs: list[PoseProgram] = []
        self.validation_q: list[np.ndarray] = []
        self.iso_q: list[np.ndarray] = []
        self._extrapolation_q: list[np.ndarray] | None = None  # drawn on first use
        self.regions = [arm_region(loaded, i) for i in range(len(self.arms))]
        for i, geom in enumerate(self.arms):
            region, robot_field = self.regions[i], f"cell.robots.{i}"
            entry = sc.cell.robots[i]
            box = (  # where the region came from: the file a user must change
                "poses region"
                if entry.region or sc.poses.region
                else f"poses region (the workspace box of its robot file, {entry.model})"
            )
            try:
                self.programs.append(PoseProgram(geom, sc.poses, region, rngs["poses"]))
            except UnreachableRegionError as exc:
                raise unreachable(loaded, i, robot_field, box, exc) from None
            try:  # the poses region is reached: a miss here is the validation box's own
                self.validation_q.append(
                    sample_in_region(
                        geom,
                        region,
                        sc.validation.count,
                        rngs["validation"],
                        sc.validation.region_scale,
                    )
                )
            except UnreachableRegionError as exc:  # too few poses in the box, or a box too small
                v = sc.validation
                field = "validation.region_scale" if v.region_scale != 1.0 else "validation.count"
                scaled = f"{v.count} validation poses (the poses region x {v.region_scale:g})"
                raise unreachable(loaded, i, field, scaled, exc) from None
            try:
                cube = iso_cube_targets(geom, region)
                what = "ISO 9283 cube points (P1-P5, scored after the episode)"
                self.iso_q.append(reach_targets(geom, cube, region, rngs["validation"], None, what))
            except UnreachableRegionError as exc:
                raise unreachable(loaded, i, robot_field, box, exc) from None
        self.n_meas = sc.poses.per_iteration
        self.n_val = sc.validation.count
        # The twin's geometry, bases included, is written before every use (_advance_truth),
        # so cells of the same arm types on other bases share one compiled model.
        self.twin = TwinModel(self.arms, twin_slots(self.n_meas, self.n_val), any_base=True)
        self._bend_ids = bending_ids(self.twin.body_ids, self.twin.payload_ids)
        self.tracker = TrackerModel(tracker_spec_of(loaded))
        self.registration = registration_of(loaded)
        rd = sc.readings
        bias = rngs["readings"].standard_normal(len(self.arms)) * rd.temperature_bias_K
        self.sensors = SensorBank(rd.temperature_lag_s, bias, rd.temperature_noise_K, self.dt)
        self.air_sensor = SensorBank(
            rd.air_temperature_lag_s, np.zeros(1), rd.air_temperature_noise_K, self.dt
        )
        # The streams that draw only normals of one size each iteration, a chunk of
        # iterations per generator call (normal_pool: the same streams, bitwise).
        A, N = len(self.arms), self.n_meas
        # One take per iteration: a pool sized to the episode draws once.
        its = sc.iterations
        self._wear_normals = NormalPool(rngs["wear"], (A, N_JOINTS), its)
        self._registration_normals = NormalPool(rngs["registration"], (6 + A * N * 3,), its)
        self._repeatability_normals = NormalPool(rngs["repeatability"], (2, A, N, 3), its)
        self._reading_normals = NormalPool(rngs["readings"], (A,), its)
        self._air_normals = NormalPool(self._air_rng, (1,), its)
        self._write_payload_truth()
        self._stack = TruthStack(self._truths, loaded.robots, self.dt)
        self._objects_seen = False
        self.schedule = DisturbanceSchedule(
            sc.disturbances, loaded.robot_ids, [r.payload_kg for r in sc.cell.robots]
        )
        self.ambient = FirstOrderTemperature(AMBIENT_TAU_S)
        self.delay_lines = [DelayLine() for _ in self.arms]
        self._queued = False  # any reading waiting in a delay line
        self._q_template: np.ndarray | None = None
        self._pose_table: tuple[np.ndarray, np.ndarray] | None = None
        self._pose_lists: list[np.ndarray] = []  # the pose lists the table was built from
        self._compliance: tuple[np.ndarray, np.ndarray] | None = None
        # The twin's pass as one compiled call (TwinModel.deflected_tool_positions); False
        # takes its Python steps, the reference the compiled pass is tested against.
        self.compiled_twin = True
        # The iteration's truth through the seen points as one compiled call where it applies
        # (front_pass); False takes the separate steps, the reference it is tested against.
        self.front_pass = True
        self._front: FrontArguments | None = None  # front_pass's arrays, built on first use
        self.iteration = 0

    @cached_property
    def seed(self) -> np.random.SeedSequence:
        """The episode's SeedSequence, its streams already spawned from it (built on first
        use, then kept: a spawn from it moves it on, as from any SeedSequence)."""
        entropy, episode = self._seed_key
        return episode_seed(entropy, episode, spawned=len(STREAMS))

    @property
    def n_arms(self) -> int:
        return len(self.arms)

    @property
    def extrapolation_q(self) -> list[np.ndarray]:
        """Each arm's held-out poses outside its region (extrapolation_poses), drawn on first
        use: they have a stream of their own that nothing else reads, so when they are drawn
        moves no other number, and an env, which never asks, does not pay for them."""
        if self._extrapolation_q is None:
            spec, rng = self.loaded.scenario.validation, self.rng["extrapolation"]
            self._extrapolation_q = [
                extrapolation_poses(geom, region, spec, rng)
                for geom, region in zip(self.arms, self.regions, strict=True)
            ]
        return self._extrapolation_q

    @property
    def truths(self) -> list[ArmTruth]:
        """Every arm's truth objects, up to date. Looking at them (or editing them) makes the
        next iteration read them again: the arrays that step them (TruthStack) never go stale."""
        if self._stack_ahead:
            self._stack.scatter(self._truths)
            self._stack_ahead = False
        self._objects_seen = True
        return self._truths

    def true_parameters(self) -> np.ndarray:
        """(A, 39) ArmTruth.effective_parameters of every arm, without touching the objects."""
        self._fresh_stack()
        return self._stack.true_parameters()

    def _fresh_stack(self) -> None:
        if self._objects_seen:
            self._stack.gather(self._truths)
            self._objects_seen = False
            self._front = None  # it holds the arrays the stack just replaced

    def __getstate__(self) -> dict:
        """Pickled and deep-copied without the front pass's tuples: their views would
        alias the old arrays, not the copy's."""
        return {**self.__dict__, "_front": None}

    def _write_payload_truth(self) -> None:
        """The payload's true centre of mass (declared point + the truth's offset) in every
        replica; its true mass is written with each call (true_positions)."""
        body_pos = self.twin.model.body_pos
        for a, t in enumerate(self.truths):
            com = np.array([0.0, 0.0, PAYLOAD_COM_M]) + t.payload.com_offset_m
            body_pos[self.twin.payload_ids[a]] = com
        ts = self.truths  # (the objects may have been edited: the next iteration reads them)
        self._mass_factor = np.array([1.0 + t.payload.mass_error for t in ts])
        self._stiffness = np.stack([t.hardening.k for t in ts])
        self._breaks = np.stack([t.hardening.t for t in ts])
        self._ei = np.stack([t.bending.ei for t in ts])
        self._bend_scale = np.array([t.bending.scale if t.bending.enabled else 0.0 for t in ts])
        self._bends = bool(np.any(self._bend_scale > 0) and np.isfinite(self._ei).any())
        tr = [t.transmission for t in ts]
        self._te = (
            np.ascontiguousarray(tr[0].orders, dtype=float),
            np.ascontiguousarray(np.stack([t.amplitude for t in tr]), dtype=float),
            np.ascontiguousarray(np.stack([t.phase for t in tr]), dtype=float),
            np.array([t.enabled for t in tr]),
        )
        self._te_on = bool(self._te[3].any())
        # encoder_angles' cache of the validation slots: (angles in, angles out), and whether
        # they hold a tail yet
        self._te_tail: tuple[np.ndarray, np.ndarray] | None = None
        self._te_known = False

    def _advance_truth(self, cond: Conditions) -> None:
        self.ambient.target_K = cond.ambient_target_K
        self.ambient.step(self.dt)
        # Every arm's wear normals in one draw: the same stream as one draw per arm in turn.
        wear = self._wear_normals.take()
        self._fresh_stack()
        x_twin, scale = self._stack.step_geometry(wear, self.ambient.value_K)
        self._stack_ahead = True
        # The registration stream: the drift's 6 normals, then the step's seating normals.
        self._registration_block = self._registration_normals.take()
        self.registration.step(self.dt, self._registration_block[:6])
        self.twin.set_geometry_all(x_twin, scale)

    def true_positions(
        self,
        q_cmd: np.ndarray,
        payload: np.ndarray,
        fault: np.ndarray,
        qvel: np.ndarray | None = None,
        qacc: np.ndarray | None = None,
    ) -> np.ndarray:
        """True tool points (A, S, 3) for encoder angles q_cmd (A, S, 6) and DECLARED payloads
        (A, S) on the twin: the true payload mass and centre of mass, the reducers'
        transmission error, hardening stiffness, backlash and the bending of the long links."""
        payload = np.asarray(payload, float)
        factor = self._mass_factor.reshape((-1,) + (1,) * (payload.ndim - 1))
        masses = payload * factor
        q_enc = self._encoder_angles(q_cmd, fault)
        c_on, b_on = self._compliance_flags()
        self._fresh_stack()
        band = self._stack.band  # wear grows the bands: the stepped state, every call
        bending = (self._bend_ids, self._ei, self._bend_scale) if self._bends else None
        compliance = (self._stiffness, self._breaks, band, c_on, b_on)
        return self.twin.deflected_tool_positions(
            masses, q_enc, qvel, qacc, compliance, bending, self.compiled_twin
        )

    def _compliance_flags(self) -> tuple[np.ndarray, np.ndarray]:
        """Each arm's compliance and backlash switches (A,), read once from the truths."""
        if self._compliance is None:
            ts = self._truths
            self._compliance = (
                np.array([t.compliance.enabled for t in ts]),
                np.array([t.backlash.enabled for t in ts]),
            )
        return self._compliance

    def _pose_template(self) -> np.ndarray:
        """The twin's commanded angles (A, S, 6) before an iteration's poses: the validation
        poses in their slots, the first of them in the spare ones."""
        if self._q_template is None:
            A, N, V, S = self.n_arms, self.n_meas, self.n_val, self.twin.slots
            self._q_template = np.zeros((A, S, 6))
            for a in range(A):
                self._q_template[a, N : N + V] = self.validation_q[a]
                self._q_template[a, N + V :] = self.validation_q[a][0]
        return self._q_template

    def _encoder_angles(self, q_cmd: np.ndarray, fault: np.ndarray) -> np.ndarray:
        """What the encoders read (A, S, 6): commanded angles + joint faults + the reducers'
        transmission error (unmodelled_kernels.encoder_angles, one call). Slots past the
        measured ones hold the validation poses, the same every iteration until a joint fault
        moves them: their error is reused while their angles are bitwise the same."""
        if not self._te_on:
            return q_cmd + fault[:, None, :]
        q_cmd = np.ascontiguousarray(q_cmd, dtype=float)
        tail_shape = (q_cmd.shape[0], q_cmd.shape[1] - self.n_meas, q_cmd.shape[2])
        if self._te_tail is None or self._te_tail[0].shape != tail_shape:
            self._te_tail = (np.empty(tail_shape), np.empty(tail_shape))
            self._te_known = False
        q_enc, _ = encoder_angles(
            q_cmd, np.ascontiguousarray(fault, dtype=float), self.n_meas, *self._te_tail,
            self._te_known, *self._te,
        )  # fmt: skip
        self._te_known = True
        return q_enc

    def step(self) -> IterationOutcome:
        k = self.iteration
        cond = self.schedule.at(k)
        A, N, V, S = self.n_arms, self.n_meas, self.n_val, self.twin.slots
        origin = self.tracker.origin
        reg = self.registration
        if self._front_applies():
            q, truth, pts, rel, skew, shift, temps, sensed, air = self._front_step(k, cond)
        else:
            self._front = None  # these steps replace arrays its tuples hold
            self._advance_truth(cond)
            q = self._pose_template().copy()
            payload = np.empty((A, S))
            payload[:] = cond.payload_kg[:, None]
            qvel, qacc = self._measured_poses(k, q, payload)
            truth = self.true_positions(q, payload, cond.fault_rad, qvel, qacc)
            # One draw for every arm: the generator's stream is the arms' draws back to back.
            normals = self._repeatability_normals.take()  # (2, A, N, 3): scatter, vibration
            sigma = self._stack.sigma_m
            pts, rel = seen_points(truth, N, normals, sigma, cond.vibration_m, origin)
            if reg.enabled:
                skew, shift = reg.rotation_and_shift(origin, self.ambient.value_K)
            temps = self._stack.temperatures(self.ambient.value_K)
            sensed = self.sensors.read(temps, self._reading_normals.take())
            ambient = np.array([self.ambient.value_K])
            air = float(self.air_sensor.read(ambient, self._air_normals.take())[0])
        seat = self._registration_block[6:].reshape(A, N, 3)
        if reg.enabled:
            rotated = rel @ skew.T  # BLAS, as TrackerRegistration.apply has it
        else:
            shift, rotated = origin, rel  # read by nothing
        if self.workspace is not None:
            collides, clearance, occluded = self.workspace.check(q[:, :N])
        else:
            collides, occluded = np.zeros((A, N), dtype=bool), np.zeros((A, N), dtype=bool)
            clearance = np.full((A, N), np.inf)
        spec = self.tracker.spec
        fresh_path = not self._queued and spec.delay_iterations <= 0 and not cond.delayed
        # The tracker's draws (TrackerModel.draws) are made in the kernel from its stream's
        # words: 6 normals and 3 uniforms a point, a margin for the ziggurat's rejections.
        words = self._tracker_words
        points, delivered, skipped, lost_occ, lost_trk, clear_min, *packed = words.call(
            drawn_readings, 9 * A * N + 64, float(spec.outlier_min_mm),
            float(spec.outlier_max_mm), pts, rotated, shift, seat, reg.seating_sigma_m,
            reg.enabled, cond.noise_factor, spec.dropout_rate + cond.dropout,
            spec.outlier_rate + cond.outlier_rate, origin, float(spec.radial_um),
            float(spec.transverse_um), float(spec.growth_um_per_m),
            float(spec.reference_distance_m), collides, occluded, clearance, q[:, :N], fresh_path,
        )  # fmt: skip
        if fresh_path:
            qc, pc, _, counts = fresh = tuple(packed)
            rows = enumerate(counts.tolist())
            batches = [[MeasurementBatch(k, qc[a, :n], pc[a, :n])] for a, n in rows]
        else:
            batches, fresh = self._delayed(k, q[:, :N], points, delivered, cond.delay), None
        self.iteration += 1
        return IterationOutcome(
            iteration=k,
            batches=batches,
            validation_truth=truth[:, N : N + V].copy(),
            conditions=cond,
            temperature_K=temps,
            skipped_collision=skipped,
            lost_occlusion=lost_occ,
            lost_tracker=lost_trk,
            clearance_m=clear_min,
            temperature_reading_K=sensed,
            payload_declared_kg=np.asarray(cond.payload_kg, float).copy(),
            fresh=fresh,
            air_temperature_reading_K=air,
        )

    def _measured_poses(
        self, k: int, q: np.ndarray, payload: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Write iteration k's commanded poses into q[:, :N] (and the programs' payloads into
        payload); return joint velocities and accelerations (A, S, 6) where a program moves."""
        N = self.n_meas
        if self._cyclic_table() is not None:  # cyclic programs: one gather for every arm
            gather_cyclic(*self._pose_table, k, N, q)
            return None, None
        qvel = qacc = None
        for a, prog in enumerate(self.programs):
            batch = prog.poses_for(k)
            q[a, :N] = batch.q
            if batch.qvel is not None:
                if qvel is None:
                    qvel, qacc = np.zeros(q.shape), np.zeros(q.shape)
                qvel[a, :N], qacc[a, :N] = batch.qvel, batch.qacc
            if batch.payload_kg is not None:
                payload[a, :N] += batch.payload_kg
        return qvel, qacc

    def _cyclic_table(self) -> tuple[np.ndarray, np.ndarray] | None:
        """poses.cyclic_table of the programs, rebuilt when a program's poses were replaced
        (and on the first iteration)."""
        lists = [p.poses for p in self.programs]
        if len(lists) != len(self._pose_lists) or any(
            a is not b for a, b in zip(lists, self._pose_lists, strict=False)
        ):
            self._pose_table, self._pose_lists = cyclic_table(self.programs), lists
            self._front = None
        return self._pose_table

    def _front_applies(self) -> bool:
        """Whether this iteration may take front_pass: the compiled twin after a first pass
        through the bindings on its model (a reused model's was in an earlier episode),
        cyclic programs."""
        return (
            self.front_pass
            and self.compiled_twin
            and self.twin.vetted
            and self._cyclic_table() is not None
        )

    def _front_step(self, k: int, cond: Conditions) -> tuple:
        """_advance_truth, the poses, true_positions, seen_points, the registration and the
        temperature readings in one compiled call (front_pass): q, truth, seen points, their
        offsets from the tracker, skew, shift, temperatures, their readings, the air's."""
        self.ambient.target_K = cond.ambient_target_K
        self.ambient.step(self.dt)
        wear = self._wear_normals.take()
        self._fresh_stack()
        self._registration_block = block = self._registration_normals.take()
        normals = self._repeatability_normals.take()
        if self._front is None:
            self._front = self._front_arguments()
        q, truth, pts, rel, _, *rest = self._front.call(
            k, wear, float(self.ambient.value_K), np.asarray(cond.payload_kg, float),
            np.ascontiguousarray(cond.fault_rad, dtype=float), normals,
            np.asarray(cond.vibration_m, float), self._te_known, block[:6],
            self._reading_normals.take(), self._air_normals.take(),
        )  # fmt: skip
        self._stack_ahead = True
        self._te_known = self._te_on
        return q, truth, pts, rel, *rest

    def _front_arguments(self) -> FrontArguments:
        """This episode's arrays for front_pass (views: the kernel writes the stack's, the
        twin's and MuJoCo's own)."""
        st, tw, N = self._stack, self.twin, self.n_meas
        hours = self.dt / 3600.0
        truth = (st.motor_K, st.motor_target, st.motor_decay, st.link_K, st.link_target,
                 st.link_decay, st.wear_on, st.drift, st.wear_sigma, math.sqrt(hours), st.band,
                 st.wear_growth * hours, st.x_geometric, st.gradient_on, st.alpha, st.a, st.d,
                 st.tool, st.thermal_on)  # fmt: skip
        geometry = (*tw.geometry_arrays(), tw.model.body_pos, tw.model.body_quat,
                    tw.model.site_pos)  # fmt: skip
        table, lengths = self._pose_table
        poses = (self._pose_template(), table, lengths, N, self._mass_factor)
        if self._te_tail is None:
            tail_shape = (self.n_arms, tw.slots - N, N_JOINTS)
            self._te_tail = (np.empty(tail_shape), np.empty(tail_shape))
            self._te_known = False
        encoders = (self._te_on, *self._te_tail, *self._te)
        c_on, b_on = self._compliance_flags()
        bending = (self._bend_ids, self._ei, self._bend_scale) if self._bends else None
        twin = tw.pass_arguments((self._stiffness, self._breaks, c_on, b_on), bending)
        seen = (st.sigma_m, self.tracker.origin)
        reg, bank, air = self.registration, self.sensors, self.air_sensor
        readings = (reg.enabled, reg.translation_m, reg.rotation_rad, reg.translation_sigma_m,
                    reg.rotation_sigma_rad, math.sqrt(hours), reg.stand_alpha_per_K,
                    *bank.lag_arguments(), *air.lag_arguments())  # fmt: skip
        return FrontArguments(truth, geometry, poses, encoders, twin, seen, readings)

    def _delayed(
        self, k: int, q: np.ndarray, points: np.ndarray, delivered: np.ndarray, delay: np.ndarray
    ) -> list[list[MeasurementBatch]]:
        """This iteration's readings (A, N) through each arm's delay line: per arm, the
        batches that arrive now (a step where no delay holds any back skips the lines)."""
        min_delay = self.tracker.spec.delay_iterations
        batches = []
        delays = delay.tolist()
        for a, (line, m) in enumerate(zip(self.delay_lines, delivered, strict=True)):
            line.push(k, max(delays[a], min_delay), MeasurementBatch(k, q[a][m], points[a][m]))
            batches.append(line.pop_ready(k))
        self._queued = any(len(line) for line in self.delay_lines)
        return batches

    def extrapolation_truth(self) -> list[np.ndarray]:
        """True tool points (V_a, 3) per arm at the extrapolation poses, at rest, in the state
        of the last step (the same truth as the last trace entry)."""
        cond = self.schedule.at(max(self.iteration - 1, 0))
        A, S = self.n_arms, self.twin.slots
        out = [np.zeros((len(q), 3)) for q in self.extrapolation_q]
        longest = max((len(q) for q in self.extrapolation_q), default=0)
        payload = np.repeat(cond.payload_kg[:, None], S, 1)
        for s0 in range(0, longest, S):
            q = np.zeros((A, S, 6))
            for a, qa in enumerate(self.extrapolation_q):
                chunk = qa[s0 : s0 + S]
                if len(chunk):
                    q[a, : len(chunk)] = chunk
                    q[a, len(chunk) :] = chunk[0]
            truth = self.true_positions(q, payload, cond.fault_rad)
            for a, qa in enumerate(self.extrapolation_q):
                n = len(qa[s0 : s0 + S])
                out[a][s0 : s0 + n] = truth[a, :n]
        return out

    def iso_cycles(self, cycles: int) -> np.ndarray:
        """Attained positions (A, cycles, 5, 3) at the ISO 9283 cube poses, at rest."""
        cond = self.schedule.at(max(self.iteration - 1, 0))
        A, S = self.n_arms, self.twin.slots
        q = np.zeros((A, S, 6))
        for a in range(A):
            q[a, :5] = self.iso_q[a]
            q[a, 5:] = self.iso_q[a][0]
        truth = self.true_positions(q, np.repeat(cond.payload_kg[:, None], S, 1), cond.fault_rad)
        rng = self.rng["iso"]
        scatter = np.stack([t.repeatability.sample((cycles, 5), rng) for t in self.truths])
        return truth[:, None, :5] + scatter


__all__ = [
    "CellSimulation",
    "ConfigError",
    "IterationOutcome",
    "MeasurementBatch",
    "WorkspaceChecker",
    "arm_region",
    "twin_slots",
]
