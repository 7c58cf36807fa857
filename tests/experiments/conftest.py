"""Shared worlds for the experiment tests."""

import pytest

from riskmap.sim import World, WorldConfig


@pytest.fixture(scope="session")
def tiny_world() -> World:
    return World.generate(0, WorldConfig.tiny())
