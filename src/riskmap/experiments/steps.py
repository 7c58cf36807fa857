"""The pipeline's steps and how they run: in order, stretches of independent steps at once.

A ``Step`` is one library call with the `riskmap` command it equals. ``run_steps`` runs a list of
them on a ``Fanout``: a step that is not ``independent`` runs in this process once every earlier
step has finished (a barrier: simulate, the dataset summary, the tables, the report); each
maximal stretch of ``independent`` steps is submitted to the workers together, in list order
(Ray starts queued tasks in that order as workers free up), so two trainings, or a training and
a drive, run at once. A step of a stretch that reads what an earlier step of the same stretch
makes (``needs`` naming that step's ``makes``: a learned drive reads its trained run) is handed
that step's task, and starts only once it is done; a step whose output already exists
(``done``) is skipped and is no dependency. Steps are announced and their results taken in list
order, so the log reads as a sequential run's (a ``shows`` step's printed text comes back and
is shown then), and the files are the same: each step is a pure function of its inputs (its
thread count included), whichever worker runs it and whatever runs beside it.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from riskmap.parallel import Fanout, Task


@dataclass(frozen=True)
class Step:
    """One stage of the experiment."""

    argv: tuple[str, ...]
    """The `riskmap` command it equals (without ``riskmap``)."""
    call: Callable[[], Any]
    """The library call that does it."""
    done: Path | None = None
    """A file whose existence means the step is done and is kept (navigation results)."""
    independent: bool = False
    """The step shares nothing with its independent neighbours but what ``needs`` names (a
    training run, an evaluation or a closed-loop drive writing its own files), so a stretch of
    such steps may go to the workers at once."""
    makes: Path | None = None
    """The folder or file it writes that later steps may read (a training step's run folder)."""
    needs: tuple[Path, ...] = ()
    """What it reads that earlier steps make (their ``makes``): in a stretch it starts only
    once those steps are done (outside a stretch every earlier step is done first anyway)."""
    shows: bool = False
    """Its call returns the text it printed (``printed``: captured where it ran, perhaps a
    worker), handed to the edge's ``show`` once it is done, in list order."""


class Announcer(Protocol):
    """Who is told, in list order, that a step begins, and what a ``shows`` step printed."""

    def announce(self, step: Step, kept: bool) -> None:
        """Step ``step`` begins (``kept``: it is skipped, its result exists)."""

    def show(self, text: str) -> None:
        """Show the text a ``shows`` step printed."""


def printed(call: Callable[..., Any], *args: Any) -> str:
    """What ``call(*args)`` printed on stdout (captured, not shown; its result is dropped)."""
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        call(*args)
    return buffer.getvalue()


def stretches(steps: Sequence[Step]) -> list[list[Step]]:
    """``steps`` cut into runs: each non-independent step alone, each maximal stretch of
    independent steps together, in order."""
    out: list[list[Step]] = []
    for step in steps:
        if step.independent and out and out[-1][-1].independent:
            out[-1].append(step)
        else:
            out.append([step])
    return out


def run_steps(steps: Sequence[Step], pool: Fanout, edge: Announcer) -> None:
    """Run ``steps`` as the module docstring says (a failing step raises its own error, after
    the steps before it in the list; what is still queued is cancelled by ``pool``'s exit)."""
    for stretch in stretches(steps):
        todo = [s for s in stretch if not (s.done is not None and s.done.exists())]
        tasks: dict[int, Task] = {}
        if len(todo) > 1:
            made: dict[Path, Task] = {}
            for step in todo:
                after = [made[p] for p in step.needs if p in made]
                tasks[id(step)] = pool.submit(_call_after, step.call, step.shows, *after)
                if step.makes is not None:
                    made[step.makes] = tasks[id(step)]
        for step in stretch:
            edge.announce(step, step not in todo)
            if id(step) in tasks:
                result = pool.result(tasks[id(step)])
            elif step in todo:
                result = step.call()
            if step.shows and step in todo:
                edge.show(str(result))


def _call_after(call: Callable[[], Any], shows: bool, *_done: Any) -> Any:
    """Run a step's call (in a worker, once the tasks passed as ``_done`` have finished); only
    a ``shows`` step's result, its text, comes back (the others' stay in the worker)."""
    result = call()
    return result if shows else None


__all__ = ["Announcer", "Step", "printed", "run_steps", "stretches"]
