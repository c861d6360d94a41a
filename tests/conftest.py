"""Shared fixtures: small scenario texts so tests stay fast."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen pictures (render_scene.py), before dm_control


def cell_text(robot: str = "ur5", extra: str = "", iterations: int = 5, **poses) -> str:
    pose_items = {"program": "grid", "count": 27, "per_iteration": 8, **poses}
    pose_line = ", ".join(f"{k}: {v}" for k, v in pose_items.items())
    return (
        f"name: test_{robot}\nseed: 3\nepisodes: 1\niterations: {iterations}\n"
        f"cell:\n  robots:\n    - {{id: r0, model: {robot}}}\n"
        f"poses: {{{pose_line}}}\nvalidation: {{count: 10}}\n{extra}"
    )


@pytest.fixture
def scenario_text():
    return cell_text
