"""Atomic file writes: the one way riskmap creates or replaces a file.

Bytes go to a ``.tmp-*`` file in the destination's folder, are flushed to disk, and the file is
renamed onto the destination (``os.replace``). A crash leaves the old file or the new one, plus at
worst a temporary file (which readers skip: names starting with ``.``).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

TEMP_PREFIX = ".tmp-"
"""Prefix of the temporary files (``DatasetWriter`` removes leftovers on open)."""


def write_atomic(path: str | Path, write: Callable[[IO[bytes]], object]) -> None:
    """Create or replace ``path`` with what ``write`` writes to an open binary file."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=TEMP_PREFIX, dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | Path, text: str) -> None:
    """Create or replace a UTF-8 text file."""
    data = text.encode("utf-8")
    write_atomic(path, lambda f: f.write(data))


def write_json_atomic(path: str | Path, value: Any) -> None:
    """Create or replace a JSON file (indented, newline-terminated), making its folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, json.dumps(value, indent=2) + "\n")
