"""Faults: the router killed mid-run in every scenario of the paper suite and in one case of each data
suite (a BARN world; an MRPB test, pose from the localizer) (lockstep, realistic): the launcher's
supervisor restarts it on the same port, the services and the launcher reconnect, and the run ends at
its goal with no contact. `make test` runs the crowd (people walking while the router is away) and the
MRPB test (the localizer's stream broken too); the other four are `slow` (`make test-slow`)."""

import signal

import pytest

from navlib import scenario as scenario_mod
from zenav.run import StackOptions, run_scenario
from zenav.testing import SHARED_DATA, free_port

pytestmark = pytest.mark.integration

SLOW = pytest.mark.slow
PAPER_SUITE = (pytest.param("paper_a_corridor", marks=SLOW), pytest.param("paper_b_utrap", marks=SLOW), "paper_c_crowd",
               pytest.param("paper_d_dynamic", marks=SLOW))
NEEDS_DATA = pytest.mark.skipif(not (SHARED_DATA / "barn").is_dir() or not (SHARED_DATA / "mrpb").is_dir(),
                                reason=f"BARN/MRPB data not at {SHARED_DATA}")
DATA_CASES = (pytest.param("barn_train_5", marks=(NEEDS_DATA, SLOW)), pytest.param("mrpb_office01add_1", marks=NEEDS_DATA))


def load_case(name, folder):
    """A built-in scenario, or a data suite's case written out for the services (as `zenav bench` does)."""
    from zenav import benchmarks as bm

    if name == "barn_train_5":
        return bm.write_scenario(bm.barn_scenario(SHARED_DATA, 5), folder)
    if name.startswith("mrpb_"):
        return bm.write_scenario(next(s for s in bm.mrpb_scenarios(SHARED_DATA) if s.name == name), folder)
    return scenario_mod.load(name)


@pytest.mark.timeout(240)
@pytest.mark.parametrize("name", (*PAPER_SUITE, *DATA_CASES))
def test_navigation_resumes_after_the_router_is_killed(name, tmp_path):
    scen = load_case(name, tmp_path / "scenario")
    killed = {"at": None, "pid": None}

    def progress(truth, state, status, sup):
        if killed["at"] is None and truth is not None and truth.stamp > 3.0:
            killed["pid"] = sup.router.proc.pid
            sup.router.proc.send_signal(signal.SIGKILL)
            killed["at"] = truth.stamp

    opts = StackOptions(mode="lockstep", port=free_port(), log_dir=tmp_path / "logs", wall_limit=200)
    result = run_scenario(scen, opts, progress=progress)
    assert killed["at"] is not None, "the run ended before the router could be killed"
    assert any(r.startswith("router exited") for r in result.restarts), result.restarts
    assert result.collisions == 0
    assert result.success, result.reason
    assert result.time > killed["at"]                 # it drove on after the outage
