"""The smoke suite of ``make test``: the paper's four scenarios (seed 0) and three BARN train worlds,
each through the real five-process stack in lockstep, must reach the goal without a collision, under the
default `realistic` conditions (docs/conditions.md: drifting odometry, base and laser latency, noisy pose).

Each run leaves its Fig. 7-style picture and the service logs under pytest's tmp folder; a failing run
names them in its message."""

from pathlib import Path

import pytest

from zenav.testing import SHARED_DATA

from zenav import benchmarks as bm
from zenav.bench import Case, RunSpec, SuiteOptions, picture, run_one
from navlib.scenario import builtin_names, load

pytestmark = pytest.mark.integration

DATA = SHARED_DATA
PAPER = [n for n in builtin_names() if n.startswith("paper_")]
# Chosen before any run, spread over the difficulty order (fill rises with the index); never test worlds.
BARN_TRAIN_SMOKE = (5, 125, 245)


def _run(case: Case, tmp_path: Path) -> None:
    opts = SuiteOptions(out=tmp_path)
    spec = RunSpec(case, "kang2008", case.scenario.seed, 0)
    m, result, scen = run_one(spec, opts)
    png = picture(tmp_path / "runs" / f"{spec.label}.png", scen, result, m)
    where = f"picture {png}, logs {tmp_path / 'logs' / spec.label}"
    assert not m.collision, f"{spec.label}: {m.collisions} collision(s) ({m.reason}); {where}"
    assert m.success, f"{spec.label}: {m.reason} after {m.time:.1f} s sim; {where}"


def test_the_paper_scenarios_exist():
    assert len(PAPER) == 4, PAPER


@pytest.mark.timeout(240)
@pytest.mark.parametrize("name", PAPER)
def test_paper_scenario_succeeds_without_collision(name, tmp_path):
    _run(Case(load(name), None, "paper"), tmp_path)


@pytest.mark.timeout(240)
@pytest.mark.skipif(not (DATA / "barn").is_dir(), reason=f"BARN data not at {DATA}")
@pytest.mark.parametrize("index", BARN_TRAIN_SMOKE)
def test_barn_train_world_succeeds_without_collision(index, tmp_path):
    assert index % bm.BARN_TEST_EVERY != 0, "the smoke suite must not run test worlds"
    _run(Case(bm.barn_scenario(DATA, index), bm.barn_reference(DATA, index).t_opt, "barn-train"), tmp_path)

