"""A dataset written as shards: several split folders made by independent writers, read as
one (``DrivingDataset([A, B, ...])``, ``riskmap train --data A B``, ``evaluate --data A B``).

Each shard is an ordinary split folder with its own manifest (one writer per folder, so writers
never collide). Read together they must agree on everything that decides what a sample means:
``Manifest.COMPARED`` (split, dt, horizon, feature names and dtype, format) and the producer's
settings, except the keys in ``SHARD_OWN_SETTINGS`` (each writer's own seed). A difference is
refused naming the field, both folders and both values. Sample ids must be unique across shards;
the samples are read in id order over all shards, so the shards ``[A, B]`` read exactly like one
folder holding A's and B's samples.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from riskmap.data.format import Manifest, read_manifest

SHARD_OWN_SETTINGS: tuple[str, ...] = ("seed",)
"""Top-level manifest settings that may differ between shards (``simulate --seed``: each
writer's worlds)."""


def shard_roots(data: str | Path | Sequence[str | Path]) -> tuple[Path, ...]:
    """The folder(s) of ``data`` (one folder, or a sequence of shards) as a tuple of paths;
    ValueError for an empty sequence or a folder named twice."""
    if isinstance(data, str | Path):
        return (Path(data),)
    roots = tuple(Path(p) for p in data)
    if not roots:
        raise ValueError("--data must name at least one split folder")
    resolved = [r.resolve() for r in roots]
    if len(set(resolved)) != len(resolved):
        raise ValueError(f"--data names a folder twice: {[str(r) for r in roots]}")
    return roots


def check_shards(roots: Sequence[Path]) -> list[Manifest]:
    """The manifests of the shard folders ``roots``, after checking that they agree with the
    first: ValueError naming the differing field, both folders and both values."""
    manifests = [read_manifest(root) for root in roots]
    first = manifests[0]
    for root, manifest in zip(roots[1:], manifests[1:], strict=True):
        differences = shard_differences(first, manifest)
        if differences:
            raise ValueError(
                f"--data shards {str(roots[0])!r} and {str(root)!r} were made with different "
                "settings; shards read as one dataset must agree (only "
                f"{', '.join(SHARD_OWN_SETTINGS)} may differ):\n  " + "\n  ".join(differences)
            )
    return manifests


def shard_differences(a: Manifest, b: Manifest) -> list[str]:
    """``name: a vs b`` for each field two shards' manifests disagree on (``Manifest.COMPARED``,
    the settings compared key by key without ``SHARD_OWN_SETTINGS``)."""
    mine, theirs = a.to_json(), b.to_json()
    lines: list[str] = []
    for name in Manifest.COMPARED:
        if name == "settings":
            lines += _settings_differences(mine[name], theirs[name], "settings")
        elif mine[name] != theirs[name]:
            lines.append(f"{name}: {mine[name]!r} vs {theirs[name]!r}")
    return lines


def _settings_differences(a: Any, b: Any, where: str) -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        lines: list[str] = []
        for key in sorted(set(a) | set(b)):
            if where == "settings" and key in SHARD_OWN_SETTINGS:
                continue
            name = f"{where}.{key}"
            if key not in a or key not in b:
                lines.append(f"{name}: {a.get(key, '(missing)')!r} vs {b.get(key, '(missing)')!r}")
            else:
                lines += _settings_differences(a[key], b[key], name)
        return lines
    return [] if a == b else [f"{where}: {a!r} vs {b!r}"]


def sample_roots(roots: Sequence[Path], ids: Sequence[Sequence[str]]) -> dict[str, Path]:
    """Sample id -> the shard holding it, from each shard's ids; ValueError naming an id that
    two shards hold."""
    where: dict[str, Path] = {}
    for root, shard_ids in zip(roots, ids, strict=True):
        for sample_id in shard_ids:
            if sample_id in where:
                raise ValueError(
                    f"sample {sample_id!r} is in both --data shards {str(where[sample_id])!r} "
                    f"and {str(root)!r}; shards must hold disjoint samples (another --seed per "
                    "simulate shard, another log per ingest shard)"
                )
            where[sample_id] = root
    return where


__all__ = [
    "SHARD_OWN_SETTINGS",
    "check_shards",
    "sample_roots",
    "shard_differences",
    "shard_roots",
]
