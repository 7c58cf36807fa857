"""Logging and progress for the `riskmap` commands: diagnostics on stderr, results on stdout.

``configure_logging(verbosity)`` sets the ``riskmap`` logger once per command (-1 quiet: errors
only; 0: info; 1 or more: debug). ``progress_bar(total, unit, desc)`` is a tqdm bar where stderr
is a terminal; elsewhere (a log file, a pipe) a plain ``desc: 40% (8/20 unit)`` line every
``PLAIN_STEP_PERCENT`` per cent through the logger, so a log file holds no carriage return;
under ``--quiet``, nothing.
"""

from __future__ import annotations

import logging
import sys
from typing import Any

LOGGER_NAME = "riskmap"
"""The root logger of the package; library modules log to ``logging.getLogger(__name__)``."""
PLAIN_STEP_PERCENT = 10
"""Percent of progress between two plain progress lines (stderr not a terminal)."""

logger = logging.getLogger(__name__)


class _Formatter(logging.Formatter):
    """``riskmap: warning: text`` (info lines without a level: ``riskmap: text``)."""

    def format(self, record: logging.LogRecord) -> str:
        text = record.getMessage()
        if record.levelno == logging.INFO:
            return f"riskmap: {text}"
        return f"riskmap: {record.levelname.lower()}: {text}"


def configure_logging(verbosity: int) -> None:
    """The ``riskmap`` logger's level and its one stderr handler: verbosity -1 (``--quiet``):
    errors only; 0: info (progress, notes, warnings); >= 1 (``--verbose``): debug."""
    level = logging.ERROR if verbosity < 0 else logging.INFO if verbosity == 0 else logging.DEBUG
    root = logging.getLogger(LOGGER_NAME)
    for handler in list(root.handlers):
        if getattr(handler, "_riskmap_cli", False):
            root.removeHandler(handler)
    handler = logging.StreamHandler(sys.stderr)  # the stream at call time (capsys swaps it)
    handler._riskmap_cli = True  # type: ignore[attr-defined]
    handler.setFormatter(_Formatter())
    root.addHandler(handler)
    root.setLevel(level)
    root.propagate = False


def progress_bar(total: float | None, unit: str, desc: str) -> Any:
    """A bar with ``update(n)``, ``n``, ``total`` (settable; None: not known yet),
    ``set_postfix(**kw)``, ``refresh()``, ``close()`` and ``with``: tqdm on a terminal, plain
    log lines elsewhere, silent under ``--quiet``."""
    if not logger.isEnabledFor(logging.INFO):
        return PlainProgress(total, unit, desc, emit=False)
    if sys.stderr.isatty():
        from tqdm import tqdm

        return tqdm(total=total, unit=unit, desc=desc, file=sys.stderr)
    return PlainProgress(total, unit, desc)


class PlainProgress:
    """Progress as one log line per ``PLAIN_STEP_PERCENT`` per cent done (and at the end)."""

    def __init__(self, total: float | None, unit: str, desc: str, emit: bool = True) -> None:
        self.total = total
        self.unit = unit
        self.desc = desc
        self.n: float = 0
        self.emit = emit
        self.postfix = ""
        self._shown = -1  # the last percent step shown

    def update(self, n: float = 1) -> None:
        self.n += n
        if not self.emit or not self.total or self.total <= 0:
            return
        step = int(100 * min(self.n / self.total, 1.0)) // PLAIN_STEP_PERCENT
        if step > self._shown:
            self._shown = step
            self._line()

    def refresh(self) -> None:
        pass

    def __enter__(self) -> PlainProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def set_postfix(self, refresh: bool = False, **values: Any) -> None:
        self.postfix = ", ".join(f"{k}={v}" for k, v in values.items())

    def close(self) -> None:
        if self.emit and self._shown < 0 and self.n > 0:
            self._line()

    def _line(self) -> None:
        percent = 100 * self.n / self.total if self.total else 100.0
        done = f"{self.n:g}/{self.total or 0:g} {self.unit}"
        extra = f", {self.postfix}" if self.postfix else ""
        logger.info("%s: %.0f%% (%s%s)", self.desc, percent, done, extra)


__all__ = ["LOGGER_NAME", "PlainProgress", "configure_logging", "progress_bar"]
