"""Atomic file writes: the one way riskmap creates or replaces a file.

Bytes go to a ``.tmp-*`` file in the destination's folder, are flushed to disk, and the file is
renamed onto the destination (``os.replace``). A crash leaves the old file or the new one, plus at
worst a temporary file (which readers skip: names starting with ``.``). The file gets the mode a
plain ``open(path, "w")`` would give it, ``0o666 & ~umask`` (0644 under the usual umask 022), not
``mkstemp``'s private 0600, so colleagues and web servers can read what riskmap writes.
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
NEW_FILE_MODE = 0o666
"""Permission bits of a new file before the umask is applied (what ``open`` uses)."""


def current_umask() -> int:
    """The process umask, read without changing it where the OS allows (Linux
    ``/proc/self/status``); elsewhere set and restored at once."""
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_atomic(path: str | Path, write: Callable[[IO[bytes]], object]) -> None:
    """Create or replace ``path`` with what ``write`` writes to an open binary file."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=TEMP_PREFIX, dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), NEW_FILE_MODE & ~current_umask())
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


def check_same_settings(path: str | Path, now: dict[str, Any], what: str, hint: str) -> None:
    """Let a command rewrite the JSON result ``path`` only if it was made with the same settings.

    now: the settings the command will record (plain JSON values); each key is compared with the
    file's ``settings`` entry of that name. Nothing happens when ``path`` does not exist.
    ValueError naming the file and every differing setting (or saying the file is unreadable)
    otherwise; ``what`` names the result ("an evaluation") and ``hint`` says how to proceed.
    """
    path = Path(path)
    if not path.exists():
        return
    try:
        saved = json.loads(path.read_text(encoding="utf-8")).get("settings", {})
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError) as error:
        raise ValueError(
            f"{path} exists but is not {what} riskmap can read ({error}); it is not replaced: "
            f"{hint}"
        ) from error
    flat_now = _flatten(json.loads(json.dumps(now)))  # tuples -> lists, as the file holds them
    flat_saved = (
        _flatten({k: saved.get(k, _MISSING) for k in now}) if isinstance(saved, dict) else {}
    )
    differing = sorted(k for k in flat_now if flat_saved.get(k, _MISSING) != flat_now[k])
    if differing:
        details = "; ".join(
            f"{k}: saved {_short(flat_saved.get(k, _MISSING))}, now {_short(flat_now[k])}"
            for k in differing
        )
        raise ValueError(f"{path} holds {what} made with other settings ({details}); {hint}")


_MISSING = "(not recorded)"


def _flatten(value: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dicts -> one dict with dotted keys (``mppi.num_samples``)."""
    out: dict[str, Any] = {}
    for key, item in value.items():
        if isinstance(item, dict) and item:
            out |= _flatten(item, f"{prefix}{key}.")
        else:
            out[f"{prefix}{key}"] = item
    return out


def _short(value: Any, limit: int = 120) -> str:
    """A setting's value for a message: its JSON, cut at ``limit`` characters."""
    text = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def check_output_file(path: str | Path, flag: str) -> None:
    """ValueError unless ``path`` can be a file riskmap writes: not a folder, in a folder that
    exists (``flag`` names the argument in the message)."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{flag} {str(path)!r} is a folder; give the path of a file to write")
    if not path.parent.is_dir():
        raise ValueError(
            f"{flag} {str(path)!r}: its folder {str(path.parent)!r} does not exist (create it)"
        )


def read_yaml(path: str | Path) -> Any:
    """``yaml.safe_load`` of a file; ValueError naming the file if it cannot be read, does not
    parse, or asks for a Python object (``!!python/...`` tags: never constructed)."""
    import yaml

    path = Path(path)
    try:
        return yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.constructor.ConstructorError as error:
        raise ValueError(
            f"{path} holds a YAML tag riskmap does not load ({error.problem}); a config.yaml "
            f"holds plain values only (mappings, lists, strings, numbers)"
        ) from error
    except (yaml.YAMLError, UnicodeDecodeError) as error:
        where = " ".join(str(error).replace('in "<unicode string>", ', "").split())
        raise ValueError(f"{path} is not valid YAML: {where}") from error
