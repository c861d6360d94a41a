"""`fleetcal bench cell` measures what it says: step-only and episode-inclusive rates, warm
and cold, with the reset inside the episode figure."""

from __future__ import annotations

from fleetcal.bench.cell import measure_all


def test_one_count_reports_every_figure() -> None:
    row = measure_all(2, steps=6, warmup=2, n_episodes=1, pettingzoo=False)
    assert row["robots"] == 2 and row["pettingzoo"] is None
    for mode in ("warm", "cold"):
        step, ep = row["step"][mode], row["episodes"][mode]
        assert step["agent_steps_per_cpu_s"] > 0 and ep["agent_steps_per_cpu_s"] > 0
        assert ep["episodes"] == 1 and ep["iterations"] == 40
        assert 0 < ep["reset_share"] < 1 and ep["reset_cpu_ms"] > 0
        assert abs(sum(step["share"].values()) - 1.0) < 1e-9
        assert step["share"]["twin"] > 0 and step["share"]["observation"] > 0
    assert row["step"]["cold"]["fcl_cache_hit_rate"] == 0.0
    # the MuJoCo passes are part of a step: their cost per arm is below a whole agent-step's
    floor = row["step"]["cold"]["mujoco_us_per_arm_step"]
    assert 0 < floor < 1e6 / row["step"]["cold"]["agent_steps_per_cpu_s"]


def test_pettingzoo_performance_benchmark_figure() -> None:
    from fleetcal.bench.cell_episodes import pettingzoo_rate

    pz = pettingzoo_rate(1, 5)  # 5 s of its own loop; short episodes so resets happen
    assert pz["turns_per_s"] > 0 and pz["cycles_per_s"] > 0
    assert pz["turns_per_s"] == pz["cycles_per_s"]  # one agent: one turn per cycle
