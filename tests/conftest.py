"""Shared fixtures: an in-process Zenoh router per test and a probe client connected to it."""

import os
import tempfile

import pytest

from zenav.testing import Probe, Router, ServiceProcess

# Services started by tests keep their state (e-stop journal, credentials) in a directory of this test
# session, never in the user's state directory. Credentials are named on their own, so a test that gives
# a service another state directory still shares the harness router's credentials.
os.environ["ZENAV_STATE_DIR"] = tempfile.mkdtemp(prefix="zenav-test-state-")
os.environ["ZENAV_CREDENTIALS_DIR"] = os.environ["ZENAV_STATE_DIR"]


def pytest_collection_finish(session):
    """Compile the services' numba kernels into the disk cache before the first test that starts service
    processes: on a fresh clone their first processes would otherwise each compile them (about 30 s of
    CPU) while a test waits on their start-up deadline. A run of unit tests alone skips it."""
    if any(item.get_closest_marker("integration") for item in session.items):
        from zenav.bench import warm_kernels

        warm_kernels()


@pytest.fixture(autouse=True)
def _own_state_dir(tmp_path_factory, monkeypatch):
    """Each test starts with an empty state directory (no e-stop or goal left by another test)."""
    monkeypatch.setenv("ZENAV_STATE_DIR", str(tmp_path_factory.mktemp("state")))


@pytest.fixture
def router():
    with Router() as r:
        yield r


@pytest.fixture
def probe(router):
    with Probe(router.endpoint) as p:
        yield p


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    item.stash[_FIRST_PROCESS] = len(ServiceProcess.started)
    yield
    del ServiceProcess.started[item.stash[_FIRST_PROCESS]:]     # keep no test's processes past it


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """A failing test's report ends with the log tail of every service process it started, so a failure
    on a CI machine can be read from its output alone."""
    outcome = yield
    report = outcome.get_result()
    if report.failed and call.when == "call":
        for proc in ServiceProcess.started[item.stash.get(_FIRST_PROCESS, 0):]:
            report.sections.append((f"service log: {proc.name} ({proc.log_path})", proc.log_tail()))


_FIRST_PROCESS = pytest.StashKey[int]()
