"""A run's log.jsonl: appending an epoch's entry, and repairing the log to the checkpoint's
epochs on resume (``reconcile_log``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from riskmap.io import write_text_atomic


def reconcile_log(
    path: Path, epoch: int, state: dict[str, Any] | None, dry_run: bool = False
) -> list[str]:
    """Make the log hold the entries of epochs 1..epoch, the checkpoint's: entries past it are
    dropped (they replay), a partial last line (a write cut short) is dropped, a lost last entry
    is restored from the checkpoint's ``log_entry``. Returns what was repaired or is still
    missing, naming the file; ValueError naming the file and line for a damaged line elsewhere.
    dry_run: report only, rewrite nothing."""
    lines = path.read_text(encoding="utf-8").splitlines() if path.exists() else []
    notes: list[str] = []
    entries: list[dict[str, Any]] = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            entry = json.loads(line)
            if not isinstance(entry, dict) or not isinstance(entry.get("epoch"), int):
                raise ValueError("not an object with an integer 'epoch'")
        except ValueError as error:  # json.JSONDecodeError is a ValueError
            if number == len(lines):
                notes.append(f"{path} line {number} is a partial entry (an interrupted write)")
                continue
            raise ValueError(
                f"{path} line {number} is not a log entry ({error}); fix or remove that line"
            ) from error
        if entry["epoch"] <= epoch:
            entries.append(entry)
    logged = {e["epoch"] for e in entries}
    last = (state or {}).get("log_entry")
    if epoch >= 1 and epoch not in logged and isinstance(last, dict) and last.get("epoch") == epoch:
        entries.append(last)
        logged.add(epoch)
        done = "restored" if not dry_run else "restorable (the next resume that trains does it)"
        notes.append(f"{path} lacked epoch {epoch}'s entry: {done} from the checkpoint")
    missing = sorted(set(range(1, epoch + 1)) - logged)
    if missing:
        notes.append(
            f"{path} lacks the entries of epochs {missing} (the checkpoint is at epoch {epoch}); "
            f"they cannot be restored"
        )
    if not dry_run and (path.exists() or entries):
        entries.sort(key=lambda e: int(e["epoch"]))
        write_text_atomic(path, "".join(json.dumps(e) + "\n" for e in entries))
    return notes


def append_jsonl(path: Path, entry: dict[str, Any]) -> None:
    """Append one entry as a JSON line."""
    with path.open("a", encoding="utf-8") as handle:
        handle.write(json.dumps(entry) + "\n")


__all__ = ["append_jsonl", "reconcile_log"]
