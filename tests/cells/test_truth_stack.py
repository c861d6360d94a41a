"""The cell steps every arm's truth, sensor, poses and delay lines as arrays; each must give
bitwise what the one-arm objects give (paired seeds rely on it)."""

from __future__ import annotations

import copy

import numpy as np

from fleetcal.cells.cell_layouts import grid_cell
from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.poses import cyclic_table
from fleetcal.cells.readings import SensorBank, TemperatureSensor
from fleetcal.cells.truth_stack import TruthStack

DT = 60.0


def _objects_step(truths, robots, normals, ambient_K):
    """One iteration the way the objects define it, arm by arm."""
    for t, steps in zip(truths, normals, strict=True):
        t.thermal.motor.step(DT)
        t.gradient.step(DT)
        t.wear.apply(DT, t.backlash, steps)
    x = np.stack(
        [t.x_geometric + t.gradient_offsets(r) for t, r in zip(truths, robots, strict=True)]
    )
    x[:, 0:30:5] += np.stack([t.wear.offset_drift for t in truths])
    scale = np.array([t.thermal.length_scale(ambient_K) for t in truths])
    return x, scale


def test_stack_steps_every_arm_bitwise_as_its_objects() -> None:
    loaded = grid_cell(4, iterations=5)
    sim = CellSimulation(loaded, 2, workspace=None)
    truths = copy.deepcopy(sim.truths)
    truths[1].wear.enabled = False  # mixed switches: every branch of the formulas
    truths[2].gradient.enabled = False
    truths[3].thermal.enabled = False
    mine = copy.deepcopy(truths)
    stack = TruthStack(mine, loaded.robots, DT)
    fused = TruthStack(copy.deepcopy(truths), loaded.robots, DT)  # step_geometry's one call
    rng = np.random.default_rng(5)
    for k in range(30):
        normals = rng.standard_normal((4, 6))
        ambient = 0.1 * k
        want_x, want_scale = _objects_step(truths, loaded.robots, normals, ambient)
        stack.step(normals)
        assert stack.parameters_with_gradient().tobytes() == want_x.tobytes()
        assert stack.length_scale(ambient).tobytes() == want_scale.tobytes()
        x, scale = fused.step_geometry(normals, ambient)
        assert x.tobytes() == want_x.tobytes() and scale.tobytes() == want_scale.tobytes()
        assert fused.band.tobytes() == stack.band.tobytes()
        want_p = np.stack([t.effective_parameters() for t in truths])
        assert stack.true_parameters().tobytes() == want_p.tobytes()
    stack.scatter(mine)
    for t, w in zip(mine, truths, strict=True):
        assert t.thermal.motor.value_K == w.thermal.motor.value_K
        assert [lk.value_K for lk in t.gradient.links] == [lk.value_K for lk in w.gradient.links]
        assert t.backlash.band.tobytes() == w.backlash.band.tobytes()
        assert t.wear.offset_drift.tobytes() == w.wear.offset_drift.tobytes()


def test_sensor_bank_reads_bitwise_as_one_sensor_each() -> None:
    rng = np.random.default_rng(1)
    for lag in (90.0, 0.0):
        bias = rng.standard_normal(5)
        ones = [TemperatureSensor(lag, float(b), 0.05) for b in bias]
        bank = SensorBank(lag, bias, 0.05, DT)
        for _ in range(20):
            true, z = rng.uniform(0, 10, 5), rng.standard_normal(5)
            want = [s.read(float(t), DT, float(v)) for s, t, v in zip(ones, true, z, strict=True)]
            assert bank.read(true, z).tobytes() == np.array(want).tobytes()


def _outcomes(sim: CellSimulation, steps: int, hook=None) -> list[bytes]:
    out = []
    for _ in range(steps):
        if hook is not None:
            hook(sim)
        o = sim.step()
        parts = [o.validation_truth, o.temperature_K, o.temperature_reading_K, o.clearance_m]
        for bs in o.batches:
            parts += [np.array([b.iteration for b in bs])]
            parts += [b.q for b in bs] + [b.points for b in bs]
        out.append(b"".join(np.ascontiguousarray(p).tobytes() for p in parts))
    return out


def test_looking_at_the_truths_changes_nothing_and_edits_take_effect() -> None:
    loaded = grid_cell(3, iterations=12)
    plain = _outcomes(CellSimulation(loaded, 4), 12)
    looked = _outcomes(CellSimulation(loaded, 4), 12, hook=lambda s: s.truths)
    assert looked == plain
    sim = CellSimulation(loaded, 4)
    sim.step()
    motor = sim.truths[0].thermal.motor
    motor.value_K = 40.0
    out = sim.step()
    want = motor.target_K + (40.0 - motor.target_K) * np.exp(-sim.dt / motor.tau_s)
    np.testing.assert_allclose(out.temperature_K[0] - sim.ambient.value_K, want, rtol=1e-12)
    assert sim.truths[0].thermal.motor.value_K == out.temperature_K[0] - sim.ambient.value_K


def test_cyclic_poses_are_the_programs_own() -> None:
    loaded = grid_cell(3, iterations=40, pose_count=27)
    sim = CellSimulation(loaded, 1, workspace=None)
    for k in range(0, 40, 7):
        q = np.zeros((3, sim.twin.slots, 6))
        sim._measured_poses(k, q, np.zeros((3, sim.twin.slots)))
        want = np.stack([p.poses_for(k).q for p in sim.programs])
        assert q[:, : sim.n_meas].tobytes() == want.tobytes()
    assert sim._pose_table is not None
    _, lengths = cyclic_table(sim.programs)
    assert list(lengths) == [len(p.poses) for p in sim.programs]
    sim.programs[1].poses = sim.programs[1].poses[:9].copy()  # replaced: the table follows
    q = np.zeros((3, sim.twin.slots, 6))
    sim._measured_poses(5, q, np.zeros((3, sim.twin.slots)))
    assert np.array_equal(q[1, : sim.n_meas], sim.programs[1].poses_for(5).q)


def test_no_delay_fast_path_equals_the_delay_lines() -> None:
    extra = (
        "disturbances:\n"
        "  - {type: comm_delay, start: 3, duration: 4, delay_iterations: 2, robots: [r1]}\n"
    )
    loaded = grid_cell(2, iterations=12, extra=extra)

    def force_lines(s: CellSimulation) -> None:
        s._queued = True  # as if a reading were waiting: every arm goes through its line

    fast = _outcomes(CellSimulation(loaded, 0), 12)
    lines = _outcomes(CellSimulation(loaded, 0), 12, hook=force_lines)
    assert fast == lines
