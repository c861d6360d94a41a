"""Each unmodelled truth effect moves the tool point the way its physics says, by the order of
magnitude its catalogue figure implies, and turns off cleanly."""

import numpy as np

from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.scenario_loader import scenario_from_text
from fleetcal.cells.unmodelled import HardeningStiffness, TrackerRegistration

ALL = ("compliance", "backlash", "thermal", "wear", "repeatability")
NEW = ("transmission", "hardening", "bending", "registration", "gradient")


def _effects(on: tuple[str, ...], extra: dict[str, str] | None = None) -> str:
    lines = ["effects:"]
    for name in ALL + NEW:
        body = f"enabled: {'true' if name in on else 'false'}"
        if extra and name in extra:
            body += ", " + extra[name]
        lines.append(f"  {name}: {{{body}}}")
    return "\n".join(lines) + "\nerrors: {joint_offset_deg: 0, length_mm: 0, twist_deg: 0, " \
        "beta_deg: 0, base_position_mm: 0, base_rotation_deg: 0, tool_mm: 0}\n"  # fmt: skip


def _sim(scenario_text, on, extra=None, robot="ur5"):
    return CellSimulation(scenario_from_text(scenario_text(robot, _effects(on, extra))), 0)


def _poses(sim):
    q = sim.validation_q[0]
    qs = np.zeros((1, sim.twin.slots, 6))
    qs[0, : len(q)] = q
    qs[0, len(q) :] = q[0]
    return qs, len(q)


def _tool(sim, qs, payload=0.0):
    S = sim.twin.slots
    return sim.true_positions(qs, np.full((1, S), payload), np.zeros((1, 6)))[0]


def test_transmission_error_is_a_joint_angle_error_of_arcminute_order(scenario_text):
    on, off = _sim(scenario_text, ("transmission",)), _sim(scenario_text, ())
    qs, n = _poses(on)
    te = on.truths[0].transmission.offset(qs[0])
    np.testing.assert_allclose(_tool(on, qs), _tool(off, qs + te[None]), atol=1e-12)
    shift = np.linalg.norm(_tool(on, qs) - _tool(off, qs), axis=1)[:n]
    rms = float(np.sqrt(np.mean(shift**2)))
    assert 10e-6 < rms < 300e-6, rms  # <= 1 arcmin p-p at ~0.5-0.8 m lever arms
    assert np.abs(te).max() <= 0.5 * np.deg2rad(1 / 60) + 1e-15  # half the p-p accuracy
    np.testing.assert_allclose(on.truths[0].transmission.offset(qs[0] + 2 * np.pi), te, atol=1e-12)


def test_hardening_catalogue_worked_example():
    # Harmonic Drive's own example: T = 60 Nm, K1 = 6.7e4, T1 = 29, K2 = 1.1e5, T2 = 108.
    h = HardeningStiffness(np.array([[6.7e4, 1.1e5, 1.2e5]]), np.array([[29.0, 108.0]]))
    np.testing.assert_allclose(-h.deflection(np.array([60.0])), [7.15e-4], rtol=2e-3)
    np.testing.assert_allclose(h.deflection(np.array([-60.0])), [7.15e-4], rtol=2e-3)


def test_hardening_sags_more_at_low_torque_than_one_constant_k(scenario_text):
    hard = _sim(scenario_text, ("compliance", "hardening"))
    lin = _sim(scenario_text, ("compliance",))
    rigid = _sim(scenario_text, ())
    qs, n = _poses(hard)
    base = _tool(rigid, qs, 5.0)
    sag_h = -(_tool(hard, qs, 5.0) - base)[:n, 2].mean()
    sag_l = -(_tool(lin, qs, 5.0) - base)[:n, 2].mean()
    assert sag_l > 0 and sag_h > 0
    # K1 = 0.55 K3, K2 = 0.8 K3: between 1.25x and 1.8x the constant-k sag.
    assert 1.2 < sag_h / sag_l < 1.85, (sag_h, sag_l)


def test_link_bending_sags_tens_of_microns_and_grows_with_payload(scenario_text):
    bend, rigid = _sim(scenario_text, ("bending",)), _sim(scenario_text, ())
    qs, n = _poses(bend)
    d0 = (_tool(bend, qs) - _tool(rigid, qs))[:n]
    d5 = (_tool(bend, qs, 5.0) - _tool(rigid, qs, 5.0))[:n]
    assert 3e-6 < -d0[:, 2].mean() < 200e-6, d0[:, 2].mean()  # downward, tens of microns
    assert -d5[:, 2].mean() > -d0[:, 2].mean() * 1.3
    assert np.abs(d0[:, 2]).mean() > np.abs(d0[:, :2]).mean()


def test_irb120_bends_less_than_ur5(scenario_text):
    def sag(robot):
        b = _sim(scenario_text, ("bending",), robot=robot)
        r = _sim(scenario_text, (), robot=robot)
        qs, n = _poses(b)
        return -(_tool(b, qs) - _tool(r, qs))[:n, 2].mean()

    assert 0 < sag("irb120") < sag("ur5")


def test_registration_drift_and_stand_growth_move_the_readings():
    reg = TrackerRegistration(5e-6, 2e-6, 11.5e-6, 1.5e-6)
    reg.step(3600.0, np.array([1.0, 0, 0, 0, 0, 0]))
    assert np.allclose(reg.translation_m, [5e-6, 0, 0])
    p = np.array([[0.5, 0.0, 0.5]])
    origin = np.array([2.5, 0.0, 1.0])
    moved = reg.apply(p, origin, ambient_K=10.0, seat=np.zeros((1, 3)))
    np.testing.assert_allclose(moved - p, [[5e-6, 0.0, 11.5e-6 * 1.0 * 10.0]], atol=1e-15)
    seated = reg.apply(p, origin, 0.0, np.ones((1, 3)))
    np.testing.assert_allclose(seated - p, [[5e-6 + 1.5e-6, 1.5e-6, 1.5e-6]], atol=1e-15)


def test_registration_moves_measurements_but_not_the_truth(scenario_text):
    on, off = _sim(scenario_text, ("registration",)), _sim(scenario_text, ())
    a, b = on.step(), off.step()
    np.testing.assert_array_equal(a.validation_truth, b.validation_truth)
    d = a.batches[0][0].points - b.batches[0][0].points
    assert 0 < np.abs(d).max() < 20e-6


def test_temperature_gradient_moves_the_tool_while_the_sensor_reads_the_same(scenario_text):
    grad = _sim(scenario_text, ("thermal", "gradient"))
    flat = _sim(scenario_text, ("thermal",))
    outs = [(grad.step(), flat.step()) for _ in range(5)]
    g, f = outs[-1]
    np.testing.assert_array_equal(g.temperature_reading_K, f.temperature_reading_K)
    d = np.linalg.norm(g.validation_truth - f.validation_truth, axis=-1)
    # 5 K motor rise, links +-50 %, 23e-6 /K over ~0.5-0.9 m: microns to tens of microns.
    assert 0.5e-6 < d.mean() < 100e-6, d.mean()
    t = grad.truths[0]
    ex = t.gradient.excess(t.thermal.motor.value_K)
    dx = t.gradient_offsets(grad.loaded.robots[0])
    np.testing.assert_allclose(dx[2:30:5], grad.loaded.robots[0].a * ex[:6] * 23e-6)
