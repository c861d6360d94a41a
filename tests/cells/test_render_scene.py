"""The picture scene: one visual arm per robot, colours that follow the state, sight lines
that end at the reflector, and the work_cell_v0 frame of a real cell."""

from __future__ import annotations

import numpy as np

from fleetcal.cells.cell_layouts import grid_cell
from fleetcal.cells.render_scene import STATE_RGBA, CellRenderer, renderer_for
from fleetcal.cells.scenario_schema import Obstacle


def _share(img: np.ndarray, rgba: tuple) -> float:
    """Fraction of pixels whose hue is close to ``rgba`` (lighting scales the brightness)."""
    want = np.asarray(rgba[:3]) / max(rgba[:3])
    px = img.reshape(-1, 3).astype(float)
    bright = px.max(1)
    ok = bright > 40
    norm = px[ok] / bright[ok, None]
    return float(np.mean(np.linalg.norm(norm - want, axis=1) < 0.12) * ok.mean())


def test_arm_colours_follow_the_state_and_sight_lines_reach_the_tool():
    loaded = grid_cell(n_robots=2, spacing_m=1.2, iterations=2, validation=3, pose_count=8)
    r = CellRenderer(
        loaded.arms,
        [Obstacle(name="table", center_m=(0.6, 0.6, 0.1), size_m=(0.4, 0.4, 0.2))],
        tracker_m=(2.5, 0.0, 1.0),
        width=240,
        height=160,
    )
    q = np.tile([0.0, -1.2, 1.2, -1.5, -1.5, 0.0], (2, 1))
    green = r.render(q, ["in_tolerance", "in_tolerance"])
    amber = r.render(q, ["out_of_tolerance", "out_of_tolerance"])
    assert _share(green, STATE_RGBA["in_tolerance"]) > 0.003
    assert _share(green, STATE_RGBA["out_of_tolerance"]) < 0.1 * _share(
        amber, STATE_RGBA["out_of_tolerance"]
    )
    tools = r.tool_points()
    d = r.physics.data
    for a in range(2):
        gid = r._sight[a]
        axis = d.geom_xmat[gid].reshape(3, 3)[:, 2]
        half = r.physics.model.geom_size[gid, 1]
        np.testing.assert_allclose(d.geom_xpos[gid] + half * axis, tools[a], atol=1e-6)
        np.testing.assert_allclose(d.geom_xpos[gid] - half * axis, r.tracker, atol=1e-6)


def test_frame_of_a_cell_after_reset():
    from fleetcal.cells.calibration_cell import CalibrationCell
    from fleetcal.cells.render_scene import cell_frame

    loaded = grid_cell(n_robots=2, spacing_m=1.2, iterations=2, validation=3, pose_count=8)
    cell = CalibrationCell(loaded, 0)
    cell.reset(0)
    img = cell_frame(renderer_for(loaded, 160, 120), cell)
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8 and img.std() > 10
