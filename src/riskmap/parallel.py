"""Fan-out of pure task functions: in this process (``workers`` 1) or on Ray (``--workers N``
local, ``--ray-address ADDR`` a cluster).

``Fanout(FanoutConfig(workers=2))`` is a context manager with ``submit(fn, *args)`` (a ``Task``;
``Task`` arguments are passed on as their results, so one task's output, a world, can feed
many) and ``result(task)``; ``map(fn, items)`` yields ``fn(item)`` in item order with a bounded
number in flight. The sequential path runs a task when its result is first asked for (a task
never asked for never runs), so a caller that submits ahead and stops early (simulate, once its
driving time is reached) does no extra work without Ray. With Ray the same functions run in
worker processes; a caller writes what they return, in order, so the files are those of a
sequential run. Ray is imported only here and only when a Ray path is asked for; without it,
``--workers N > 1`` is refused saying how to install it (``pip install 'riskmap[ray]'``).

Each local worker runs its numerical libraries on ``cores // workers`` threads (at least 1),
so N workers do not oversubscribe the machine.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

INSTALL_HINT = "pip install 'riskmap[ray]'"
"""How to install the optional Ray extra (said by every refusal that needs it)."""
CONNECT_TIMEOUT_S = 5.0
"""How long a ``--ray-address host:port`` may take to accept a TCP connection [s]."""
CANCEL_WAIT_S = 30.0
"""How long ``close`` waits for cancelled tasks to stop [s]."""
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
"""Environment variables that cap a worker's threads (set for Ray's local workers)."""


@dataclass(frozen=True)
class FanoutConfig:
    """How a command spreads its independent tasks (runs, batches, drives)."""

    workers: int = 1
    """Worker processes (an integer >= 1); 1 runs every task in this process, without Ray;
    N > 1 starts a local Ray runtime with N CPUs (needs ``riskmap[ray]``)."""
    ray_address: str | None = None
    """Join this Ray cluster (``host:port``, ``auto`` or ``ray://host:port``) instead of
    starting a local runtime; its workers must see the output folder."""

    def __post_init__(self) -> None:
        check_workers(self.workers)
        if self.ray_address is not None and not str(self.ray_address).strip():
            raise ValueError("--ray-address must name a Ray cluster (host:port or auto), got ''")

    @property
    def uses_ray(self) -> bool:
        """Whether the tasks run on Ray (more than one worker, or a cluster)."""
        return self.workers > 1 or self.ray_address is not None


TOKEN_AUTH_LOGGER = "ray._private.authentication.authentication_token_setup"
"""The Ray logger that announces token authentication at every local start."""


def start_local_runtime(ray: Any, workers: int, threads: int) -> None:
    """A local Ray runtime of ``workers`` CPUs whose workers run ``threads`` threads each. Ray
    keeps its default (token authentication); only its announcement of that default, printed at
    every command, is held back."""
    env = {name: str(threads) for name in THREAD_VARIABLES}
    announcer = logging.getLogger(TOKEN_AUTH_LOGGER)
    level = announcer.level
    announcer.setLevel(logging.ERROR)
    try:
        ray.init(
            address="local",
            num_cpus=workers,
            include_dashboard=False,
            log_to_driver=False,
            configure_logging=False,
            runtime_env={"env_vars": env},
        )
    except (ConnectionError, RuntimeError, TimeoutError) as error:
        raise ValueError(
            f"--workers {workers}: could not start a local Ray runtime ({error}); "
            "run with --workers 1, or start one with `ray start --head` and pass --ray-address"
        ) from None
    finally:
        announcer.setLevel(level)


def join_cluster(ray: Any, address: str) -> None:
    """Join the Ray cluster at ``address`` (checked reachable first)."""
    check_reachable(address)
    try:
        ray.init(address=address, log_to_driver=False, configure_logging=False)
    except (ConnectionError, RuntimeError, TimeoutError) as error:
        raise ValueError(
            f"--ray-address {address}: could not join a Ray cluster there ({error}); "
            "start one with `ray start --head` or leave --ray-address out"
        ) from None


def check_workers(workers: Any) -> int:
    """``workers`` if it is an integer >= 1, else ValueError naming ``--workers``."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"--workers must be an integer >= 1 (1 runs without Ray), got {workers!r}")
    return workers


def worker_threads(workers: int, cores: int | None = None) -> int:
    """Threads each of ``workers`` local workers may use on ``cores`` cores (default: the cores
    this process may run on, ``usable_cores``): ``cores // workers``, at least 1."""
    return max(1, (cores or usable_cores()) // max(workers, 1))


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity, e.g. under ``taskset``), else the
    machine's."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0)) or 1
    return os.cpu_count() or 1


@dataclass
class Task:
    """One submitted call; ``Fanout.result`` gives its value."""

    fn: Callable[..., Any] | None
    """The call (sequential path; None once run)."""
    args: tuple[Any, ...] = ()
    """Its arguments (``Task`` arguments resolved when it runs)."""
    ref: Any = None
    """Ray's ObjectRef (Ray path)."""
    value: Any = None
    """The result, once computed (sequential path)."""
    done: bool = False
    """Whether ``value`` holds the result."""


@dataclass
class Fanout:
    """Runs tasks sequentially or on Ray per ``config``; use as a context manager (a local Ray
    runtime it started is shut down on exit; tasks still queued are cancelled)."""

    config: FanoutConfig = field(default_factory=FanoutConfig)
    """Workers and cluster address."""
    _ray: Any = None
    _remote: Any = None
    _started: bool = False
    _outstanding: list[Task] = field(default_factory=list)

    def __enter__(self) -> Fanout:
        if self.config.uses_ray:
            self._start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        self.close(force=exc_type is not None)

    @property
    def workers(self) -> int:
        """Tasks that run at once."""
        return self.config.workers

    def _start(self) -> None:
        try:
            import ray
        except ImportError:
            raise ValueError(
                f"--workers {self.config.workers} runs on Ray, which is not installed: "
                f"{INSTALL_HINT} (or use --workers 1)"
            ) from None
        self._ray = ray
        threads = worker_threads(self.config.workers)
        if not ray.is_initialized():
            address = self.config.ray_address
            if address is None:
                start_local_runtime(ray, self.config.workers, threads)
            else:
                join_cluster(ray, address)
            self._started = True
        self._remote = ray.remote(num_cpus=1, max_retries=0)(_run_with_threads)
        self._threads = threads

    def submit(self, fn: Callable[..., Any], *args: Any) -> Task:
        """``fn(*args)`` as a task (``Task`` arguments are replaced by their results)."""
        if self._remote is None:
            return Task(fn, args)
        refs = tuple(a.ref if isinstance(a, Task) else a for a in args)
        task = Task(None, ref=self._remote.remote(self._threads, fn, *refs))
        self._outstanding.append(task)
        return task

    def share(self, value: Any) -> Task:
        """``value`` as a task argument sent to the workers once (Ray's object store), not once
        per task (a costmapper, a dataset)."""
        if self._remote is None:
            return Task(None, value=value, done=True)
        return Task(None, ref=self._ray.put(value))

    def result(self, task: Task) -> Any:
        """The task's value (computed now on the sequential path; the task's own exception,
        e.g. a ValueError, is raised here)."""
        if task.ref is None:
            if not task.done:
                fn, task.fn = task.fn, None
                args = tuple(self.result(a) if isinstance(a, Task) else a for a in task.args)
                assert fn is not None
                task.value, task.done, task.args = fn(*args), True, ()
            return task.value
        try:
            value = self._ray.get(task.ref)
        except self._ray.exceptions.RayTaskError as error:
            cause = getattr(error, "cause", None)
            if isinstance(cause, ValueError | OSError):  # bad input: the worker's own message
                raise cause from None
            raise error.as_instanceof_cause() from None
        if task in self._outstanding:
            self._outstanding.remove(task)
        return value

    def release(self, task: Task) -> None:
        """Drop ``task`` (its result is no longer needed: a world whose runs are done), so a
        Ray runtime may free it."""
        if task in self._outstanding:
            self._outstanding.remove(task)
        task.ref, task.value, task.args = None, None, ()

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        """``fn(item)`` for each item, in item order, at most ``2 * workers`` in flight."""
        pending: deque[Task] = deque()
        source = iter(items)
        window = 2 * self.workers if self._remote is not None else 1
        for item in source:
            pending.append(self.submit(fn, item))
            if len(pending) >= window:
                yield self.result(pending.popleft())
        while pending:
            yield self.result(pending.popleft())

    def close(self, force: bool = False) -> None:
        """Cancel what is still queued or running (its results are not wanted), and shut down
        a local runtime this object started. ``force`` (on the way out of an exception, e.g.
        Ctrl-C) kills the workers running such tasks; otherwise a running task is interrupted
        and its worker lives on, with its imports and compiled kernels, for the next command
        on the same runtime (a pipeline's steps, a benchmark's repeats): a killed worker is
        replaced by a fresh process that imports riskmap and loads numba's kernels again."""
        if self._ray is None:
            return
        for task in self._outstanding:
            with contextlib.suppress(Exception):  # already finished or gone: nothing to cancel
                self._ray.cancel(task.ref, force=force)
        refs = [t.ref for t in self._outstanding if t.ref is not None]
        if refs:  # let the cancellations land before a runtime we own goes down
            self._ray.wait(refs, num_returns=len(refs), timeout=CANCEL_WAIT_S)
        self._outstanding.clear()
        if self._started:
            self._ray.shutdown()
            self._started = False
        self._remote = None


def check_reachable(address: str) -> None:
    """ValueError naming ``--ray-address`` unless ``host:port`` accepts a TCP connection
    within ``CONNECT_TIMEOUT_S`` (``auto`` and ``ray://`` addresses are left to Ray)."""
    if address == "auto":
        return
    bare = address.removeprefix("ray://")
    host, sep, port = bare.rpartition(":")
    if not sep or not port.isdigit() or not host:
        raise ValueError(
            f"--ray-address must be host:port, ray://host:port or auto, got {address!r}"
        )
    try:
        with socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S):
            pass
    except OSError as error:
        raise ValueError(
            f"--ray-address {address}: no Ray cluster answers there ({error.strerror or error}); "
            "start one with `ray start --head` or leave --ray-address out"
        ) from None


def _run_with_threads(threads: int, fn: Callable[..., Any], *args: Any) -> Any:
    """In a worker: cap torch's and numba's threads at ``threads``, then ``fn(*args)``."""
    import sys

    if "torch" in sys.modules:
        import torch

        if torch.get_num_threads() != threads:
            torch.set_num_threads(threads)
    if "numba" in sys.modules:
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    return fn(*args)


__all__ = [
    "INSTALL_HINT",
    "Fanout",
    "FanoutConfig",
    "Task",
    "check_reachable",
    "check_workers",
    "usable_cores",
    "worker_threads",
]
