"""Where a result came from: the code's git revision, recorded beside configs and results."""

from __future__ import annotations

import subprocess
from pathlib import Path


def git_revision() -> str:
    """The HEAD commit of the checkout riskmap runs from, or "unknown" (not a git checkout, no
    git, or git too slow)."""
    try:
        result = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).parent,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    return result.stdout.strip() or "unknown"
