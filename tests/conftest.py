"""Shared fixtures: an in-process Zenoh router per test and a probe client connected to it."""

import pytest

from zenav.testing import Probe, Router


@pytest.fixture
def router():
    with Router() as r:
        yield r


@pytest.fixture
def probe(router):
    with Probe(router.endpoint) as p:
        yield p
