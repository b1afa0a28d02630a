"""tools/vs_sumo_driver.py's reference: SUMO's own driver on the ego's route, its time and the
vehicles it touched on the way (at a junction where no one yields, SUMO's drivers drive through
each other)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from netbuild import wide_crossroads

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
import vs_sumo_driver  # noqa: E402


def _stream_across(run_dir: Path) -> None:
    """background.rou.xml: a car every 1.5 s at its top speed from the north arm to the south one."""
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "background.rou.xml").write_text(
        '<routes><route id="ns" edges="NC CS"/>'
        '<flow id="s" route="ns" begin="0" end="200" period="1.5" departSpeed="max" departLane="best"/></routes>')


@pytest.mark.parametrize("junction_type, touches", [("unregulated", True), ("priority", False)])
def test_sumo_drivers_time_comes_with_the_cars_it_drove_through(tmp_path, junction_type, touches):
    """A stream across the ego's route, W to E, at a crossroads: where the junction is
    unregulated SUMO's driver crosses the stream at 3 m/s without braking and its body runs into
    cars (counted); where the W-E road has priority the stream yields to it and it touches none.
    Both arrive."""
    network = wide_crossroads(tmp_path, 10.0, 1, junction_type=junction_type)
    run_dir = tmp_path / "run"
    _stream_across(run_dir)
    drive = vs_sumo_driver.sumo_driver_time(str(network.path), run_dir, ["WC", "CE"], 0, 0.0, 3.0, (), 400.0)
    assert drive.time_s is not None and drive.time_s > 250.0 / 3.0
    assert (drive.touched > 0) == touches, drive
