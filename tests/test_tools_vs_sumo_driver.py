"""tools/vs_sumo_driver.py's reference: SUMO's own driver on the ego's route, its time and the
vehicles it touched on the way (at a junction where no one yields, SUMO's drivers drive through
each other)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from netbuild import plain_network, wide_crossroads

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
    drive = vs_sumo_driver.sumo_driver_time(str(network.path), run_dir, ["WC", "CE"], 0, 0.0, 3.0, (), 400.0, 42)
    assert drive.time_s is not None and drive.time_s > 250.0 / 3.0
    assert (drive.touched > 0) == touches, drive


def test_sumo_drivers_run_draws_the_background_with_the_ego_runs_seed(tmp_path):
    """The background's speed factors are SUMO's draws (its --seed). A slow leader drawn from a
    wide speed-factor distribution holds SUMO's driver behind it for 250 m: the same seed gives
    the same time, and another seed another one, so the reference is run with the ego run's seed
    (one_run passes it), not SUMO's default."""
    network = wide_crossroads(tmp_path, 10.0, 1)
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "background.rou.xml").write_text(
        '<routes><vType id="slow" speedFactor="norm(0.15,0.05)"/>'
        '<vehicle id="lead" type="slow" depart="0" departPos="15" departSpeed="max"><route edges="WC CE"/></vehicle></routes>')
    times = [vs_sumo_driver.sumo_driver_time(str(network.path), run_dir, ["WC", "CE"], 0, 0.0, 3.0, (), 900.0, seed).time_s
             for seed in (1, 1, 2)]
    assert None not in times and times[0] > 250.0 / 3.0 + 5.0, times
    assert times[0] == times[1] != times[2], times


_NODES = ('<nodes><node id="A" x="0" y="0"/><node id="B" x="100" y="0"/>'
          '<node id="C" x="0" y="50"/><node id="D" x="100" y="50"/></nodes>')


@pytest.mark.parametrize("allow, message", [
    ("bicycle", "random pairs need two roads that passenger cars may drive, it has 0"),
    ("passenger", "no passenger route between any of"),
])
def test_random_pairs_on_a_network_without_them_is_one_error_line(tmp_path, capsys, allow, message):
    """Two roads that do not meet: where passenger cars may not drive them there are no roads to
    pair, where they may there is no route between them. Each tool that draws random pairs says so
    in one line and exits 2 (a traceback before), and so for a missing network file."""
    import body_overlaps
    import soak

    network = plain_network(tmp_path, "apart", _NODES,
                            f'<edges><edge id="AB" from="A" to="B" allow="{allow}"/>'
                            f'<edge id="CD" from="C" to="D" allow="{allow}"/></edges>')
    for net, expected in ((str(network.path), message), (str(tmp_path / "missing.net.xml"), "network file not found")):
        for main in (vs_sumo_driver.main, soak.main, body_overlaps.main):
            assert main(["--net", net, "--random", "2", "--out", str(tmp_path / "out")]) == 2
            err = capsys.readouterr().err
            assert err.startswith("error: ") and expected in err and err.count("\n") == 1, err
    assert not (tmp_path / "out").exists()
