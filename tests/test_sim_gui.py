"""sumo-gui under Xvfb: the planned path drawn as a polygon, the view tracking the ego (checked in a
gui.screenshot), and `run --gui` arriving. Skipped where Xvfb is not installed."""

from __future__ import annotations

import os
import shutil
import subprocess
import time

import matplotlib.image as mpimg
import numpy as np
import pytest

import sumo_crossroads
from sumo_crossroads.cli import main
from sumo_crossroads.network import fig1_net_path
from sumo_crossroads.sim.gui import PATH_COLOR, show_path, track

pytestmark = pytest.mark.skipif(shutil.which("Xvfb") is None, reason="needs Xvfb (apt-get install xvfb)")


@pytest.fixture(scope="module")
def display():
    for number in range(90, 110):
        if not os.path.exists(f"/tmp/.X11-unix/X{number}") and not os.path.exists(f"/tmp/.X{number}-lock"):
            break
    proc = subprocess.Popen(["Xvfb", f":{number}", "-screen", "0", "1280x900x24"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)
    old = os.environ.get("DISPLAY")
    os.environ["DISPLAY"] = f":{number}"
    yield f":{number}"
    if old is None:
        os.environ.pop("DISPLAY", None)
    else:
        os.environ["DISPLAY"] = old
    proc.terminate()
    proc.wait(10)


def _mask(img: np.ndarray, rgb) -> np.ndarray:
    return np.all(np.abs(img[..., :3] - np.asarray(rgb[:3]) / 255.0) < 0.08, axis=-1)


def test_the_gui_draws_the_path_and_follows_the_ego(display, tmp_path):
    shot = tmp_path / "gui.png"
    with sumo_crossroads.simulation(["-n", fig1_net_path(), "--step-length", "0.1", "--start", "--quit-on-end",
                                     "--window-size", "800,600", "--delay", "0"], gui=True) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "r11", "r15")
        show_path(sim, "ego__path", ego.plan.path)
        assert "ego__path" in sim.polygon.getIDList()
        steps, tracked = 0, False
        while ego.step() and steps < 905:
            sim.simulationStep()
            steps += 1
            if ego.departed and not tracked:
                track(sim, "ego", zoom=800)
                tracked = True
            if steps == 900:
                sim.gui.screenshot("View #0", str(shot))
                ego_xy = sim.vehicle.getPosition("ego")
                centre = sim.gui.getOffset("View #0")
    img = mpimg.imread(shot)
    assert _mask(img, PATH_COLOR).sum() > 200  # the path polygon is on the picture
    assert np.hypot(ego_xy[0] - centre[0], ego_xy[1] - centre[1]) < 5.0  # the view is on the ego
    ego_px = np.argwhere(_mask(img, (220, 30, 30)))  # the ego's colour
    assert len(ego_px) > 20
    h, w = img.shape[:2]
    cy, cx = ego_px.mean(axis=0)
    assert abs(cx - w / 2) < 0.2 * w and abs(cy - h / 2) < 0.25 * h


def test_run_with_the_gui_arrives(display, tmp_path, capsys):
    out = tmp_path / "gui"
    assert main(["run", "r11", "r15", "--gui", "--step-length", "0.5", "--out", str(out), "--quiet",
                 "--no-figures"]) == 0
