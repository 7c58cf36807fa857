"""One local Ray runtime for the whole session (starting one costs seconds): every
``Fanout`` with ``workers > 1`` in these tests finds it running and uses it."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from riskmap.parallel import THREAD_VARIABLES


@pytest.fixture(scope="session")
def ray_runtime() -> Iterator[Any]:
    """``ray`` with a local runtime of 2 CPUs, one thread per worker; shut down at the end."""
    ray = pytest.importorskip("ray")
    ray.init(
        address="local",
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        configure_logging=False,
        runtime_env={"env_vars": dict.fromkeys(THREAD_VARIABLES, "1")},
    )
    yield ray
    ray.shutdown()
