"""Fault: the laser goes silent for a second mid-run while the world goes on (a USB hiccup, a driver
restarting; ``sim.scan_outages``). The base stops by the watchdogs, no contact, and the run goes on to its
goal once scans come back (realistic; lockstep in the crowd, realtime on the default course)."""

import numpy as np
import pytest

from navlib import scenario as scenario_mod
from services.runtime import load_config
from zenav.run import StackOptions, run_scenario
from zenav.testing import free_port

pytestmark = pytest.mark.integration

START, LENGTH = 3.0, 1.0
#: realtime runs in wall time: the default course's goal brought in past its pillar (5.6 m of path, not
#: 8.3), which still leaves several seconds of driving after the outage
NEAR_GOAL = (6.3, 3.0, 0.0)


@pytest.mark.timeout(200)
@pytest.mark.parametrize("name, mode", [("paper_c_crowd", "lockstep"), ("default", "realtime")])
def test_a_scan_outage_stops_the_base_and_the_run_goes_on(name, mode, tmp_path):
    scen = scenario_mod.load(name)
    if mode == "realtime":
        scen = scen.model_copy(update={"goal": scen.goal.model_copy(update={"pose": NEAR_GOAL})})
    opts = StackOptions(mode=mode, port=free_port(), log_dir=tmp_path / "logs", wall_limit=150,
                        overrides=[f"sim.scan_outages=[[{START}, {LENGTH}]]"])
    result = run_scenario(scen, opts)
    assert result.collisions == 0
    assert result.success, result.reason
    traj = np.array(result.trajectory)               # t, x, y, yaw, v, w, clearance
    t, v = traj[:, 0] - traj[0, 0], traj[:, 4]
    assert v[np.searchsorted(t, START - 0.2)] > 0.2                    # driving into the outage
    stop_by = START + load_config().sim.base_watchdog + 0.4             # the base's watchdog, then its dynamics
    quiet = (t >= stop_by) & (t < START + LENGTH)
    assert quiet.any() and np.all(np.abs(v[quiet]) < 0.02), v[(t >= START) & (t < START + LENGTH + 0.3)]
    assert v[t > START + LENGTH + 1.0].max() > 0.2                     # and on again after it
    assert "scan outage from t=3.00" in (tmp_path / "logs" / "sensor_sim.log").read_text()
