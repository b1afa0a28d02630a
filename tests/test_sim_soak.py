"""A 10-seed slice of the Fig. 1 soak (tools/soak.py runs 100): the paper's routes among 150-300
background vehicles, zero collisions involving the ego, arrival, tracking within 0.4 m."""

from __future__ import annotations

import pytest

from sumo_crossroads.sim.scenario import RunConfig, run_scenario

PAPER_ROUTES = (("r1", "r6"), ("r17", "r13"), ("r16", "r14"), ("r10", "r20"), ("r11", "r15"))


@pytest.mark.parametrize("seed", range(1, 11))
def test_fig1_soak_slice(seed, tmp_path):
    origin, destination = PAPER_ROUTES[seed % len(PAPER_ROUTES)]
    traffic = 150 + 150 * (seed - 1) // 9
    cfg = RunConfig(origin=origin, destination=destination, out_dir=str(tmp_path / "run"), traffic=traffic,
                    seed=seed, figures=False, fcd="none")
    m = run_scenario(cfg, progress=False).metrics
    assert m["collisions_ego"] == 0, m["ego_collisions"]
    assert m["reached_destination"], m.get("stuck")
    assert m["max_abs_lateral_error_m"] <= 0.4
