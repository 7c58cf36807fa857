"""``riskmap.parallel`` without Ray: the settings it refuses, the sequential path's order and
laziness, and the refusals of the Ray path that need no runtime (not installed, no cluster)."""

from __future__ import annotations

import logging
import socket
import sys
from pathlib import Path

import pytest

from riskmap.cli import main
from riskmap.parallel import (
    INSTALL_HINT,
    TOKEN_AUTH_LOGGER,
    Fanout,
    FanoutConfig,
    Task,
    check_reachable,
    check_workers,
    start_local_runtime,
    worker_threads,
)


@pytest.mark.parametrize("workers", [0, -1, -8, 1.5, True, "2"])
def test_workers_below_one_or_not_an_integer_is_refused(workers: object) -> None:
    with pytest.raises(ValueError, match=r"--workers must be an integer >= 1 .*got"):
        check_workers(workers)
    with pytest.raises(ValueError, match="--workers"):
        FanoutConfig(workers=workers)  # type: ignore[arg-type]


def test_one_worker_uses_no_ray_and_more_or_an_address_do() -> None:
    assert not FanoutConfig().uses_ray
    assert FanoutConfig(workers=2).uses_ray
    assert FanoutConfig(ray_address="auto").uses_ray


@pytest.mark.parametrize(
    ("workers", "cores", "threads"), [(1, 2, 2), (2, 2, 1), (3, 2, 1), (4, 16, 4), (3, 16, 5)]
)
def test_each_worker_gets_its_share_of_the_cores(workers: int, cores: int, threads: int) -> None:
    assert worker_threads(workers, cores) == threads


def test_the_sequential_path_runs_a_task_once_and_only_when_asked() -> None:
    calls: list[str] = []

    def world(seed: int) -> int:
        calls.append(f"world {seed}")
        return 10 * seed

    def run(w: int, index: int) -> int:
        calls.append(f"run {index}")
        return w + index

    with Fanout() as pool:
        shared = pool.submit(world, 4)
        first, second, never = (pool.submit(run, shared, i) for i in range(3))
        assert calls == []  # nothing ran at submit
        assert pool.result(second) == 41
        assert pool.result(first) == 40
        assert pool.result(first) == 40  # asked twice, ran once
    assert calls == ["world 4", "run 1", "run 0"]  # the world once; `never` never ran
    assert not never.done


def test_map_keeps_the_item_order() -> None:
    with Fanout() as pool:
        assert list(pool.map(lambda x: x * x, [3, 1, 2])) == [9, 1, 4]


def test_without_ray_more_than_one_worker_says_how_to_install_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(ValueError, match=r"--workers 2 .*not installed") as error:
        Fanout(FanoutConfig(workers=2)).__enter__()
    assert INSTALL_HINT in str(error.value)
    assert INSTALL_HINT == "pip install 'riskmap[ray]'"


def closed_port() -> int:
    """A local TCP port nothing listens on (bound, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_an_address_where_nothing_listens_is_refused_by_name() -> None:
    address = f"127.0.0.1:{closed_port()}"
    with pytest.raises(ValueError, match=f"--ray-address {address}: no Ray cluster answers"):
        check_reachable(address)
    with pytest.raises(ValueError, match="host:port"):
        check_reachable("no-port-here")


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--out", "{out}", "--preset", "tiny", "--workers", "0"],
        ["simulate", "--out", "{out}", "--preset", "tiny", "--workers", "-3"],
        ["simulate", "--out", "{out}", "--preset", "tiny", "--ray-address", "{address}"],
        ["evaluate", "--method", "zero", "--data", "{data}", "--out", "{out}", "--workers", "0"],
        ["navigate", "--method", "zero", "--out", "{out}", "--preset", "tiny", "--workers", "0"],
        ["ingest", "{data}", "--out", "{out}", "--workers", "0"],
        ["demo", "--preset", "tiny", "--out", "{out}", "--workers", "0"],
        ["demo", "--preset", "tiny", "--out", "{out}", "--ray-address", "{address}"],
    ],
    ids=lambda argv: " ".join(a for a in argv[:1] + argv[-2:-1]),
)
def test_the_commands_refuse_bad_fanout_settings_and_write_nothing(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    values = {
        "out": str(out),
        "data": str(tmp_path / "data"),
        "address": f"127.0.0.1:{closed_port()}",
    }
    (tmp_path / "data").mkdir()
    code = main([a.format(**values) for a in argv])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("riskmap: error: ")
    assert "--workers must be an integer >= 1" in err or "no Ray cluster answers" in err
    assert "Traceback" not in err
    assert not out.exists()  # nothing half-written


class _AnnouncingRay:
    """A stand-in for ``ray`` whose ``init`` announces token auth as Ray 2.60's does."""

    def __init__(self) -> None:
        self.init_kwargs: dict[str, object] = {}

    def init(self, **kwargs: object) -> None:
        self.init_kwargs = kwargs
        logging.getLogger(TOKEN_AUTH_LOGGER).warning("Token authentication is enabled ...")
        logging.getLogger(TOKEN_AUTH_LOGGER).error("a real problem")


def test_a_local_start_holds_back_only_the_token_auth_announcement(
    caplog: pytest.LogCaptureFixture,
) -> None:
    fake = _AnnouncingRay()
    with caplog.at_level(logging.WARNING):
        start_local_runtime(fake, workers=2, threads=1)
    assert [r.getMessage() for r in caplog.records] == ["a real problem"]
    assert fake.init_kwargs["num_cpus"] == 2
    assert logging.getLogger(TOKEN_AUTH_LOGGER).level == logging.NOTSET  # restored


class _CancellingRay:
    """A stand-in for ``ray`` that records how ``close`` cancels and waits."""

    def __init__(self) -> None:
        self.cancelled: list[tuple[str, bool]] = []
        self.waited: list[str] = []

    def cancel(self, ref: str, force: bool = False) -> None:
        self.cancelled.append((ref, force))

    def wait(self, refs: list[str], num_returns: int, timeout: float) -> None:
        self.waited = list(refs)


def _pool_with_outstanding(fake: _CancellingRay) -> Fanout:
    pool = Fanout(FanoutConfig(workers=2), _ray=fake, _remote=object())
    pool._outstanding.extend(Task(None, ref=name) for name in ("a", "b"))
    return pool


def test_a_normal_exit_interrupts_queued_tasks_and_keeps_their_workers() -> None:
    fake = _CancellingRay()
    _pool_with_outstanding(fake).__exit__(None, None, None)  # leaving ``with`` normally
    assert fake.cancelled == [("a", False), ("b", False)]  # not force: workers live on
    assert fake.waited == ["a", "b"]


def test_an_exit_on_an_exception_kills_the_workers_of_queued_tasks() -> None:
    fake = _CancellingRay()
    _pool_with_outstanding(fake).__exit__(KeyboardInterrupt, KeyboardInterrupt(), None)
    assert fake.cancelled == [("a", True), ("b", True)]  # Ctrl-C stops at once
