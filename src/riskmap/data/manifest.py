"""The manifest of a split (``manifest.json``): what made it, compared on resume."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from riskmap.data.layout import FEATURE_DTYPES, FORMAT_VERSION, MANIFEST_FILE, SPLITS


@dataclass(frozen=True)
class Manifest:
    """What made a split; two runs may write into one folder only if their manifests agree."""

    split: str
    """``"train"`` or ``"test"``."""
    settings: dict[str, Any]
    """The producer's settings as plain JSON (e.g. preset, seeds, dt, horizon, MapConfig as a
    dict); compared exactly on resume."""
    dt_s: float
    """Time between consecutive expert states [s]; finite and > 0."""
    horizon_steps: int
    """T, the expert states per sample; >= 1."""
    feature_names: tuple[str, ...]
    """The C layer names of every sample's features, in order."""
    features_dtype: str = "float16"
    """On-disk dtype of the features (``FEATURE_DTYPES``); loaded as float32."""
    format_version: int = FORMAT_VERSION
    """Layout version (``FORMAT_VERSION``)."""
    created: str = ""
    """When the split was created (ISO 8601, UTC); not compared on resume."""
    riskmap_version: str = ""
    """riskmap version that created the split; not compared on resume."""

    COMPARED: ClassVar[tuple[str, ...]] = (
        "format_version",
        "split",
        "dt_s",
        "horizon_steps",
        "feature_names",
        "features_dtype",
        "settings",
    )
    """Fields that must agree between a folder's manifest and a writer that resumes it."""

    def __post_init__(self) -> None:
        if self.split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {self.split!r}")
        if not isinstance(self.settings, dict):
            raise ValueError(f"settings must be a dict, got {type(self.settings).__name__}")
        object.__setattr__(self, "settings", canonical_json(self.settings, "settings"))
        dt_s = float(self.dt_s)
        if not (math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s must be a finite number > 0 [s], got {self.dt_s!r}")
        object.__setattr__(self, "dt_s", dt_s)
        if int(self.horizon_steps) != self.horizon_steps or self.horizon_steps < 1:
            raise ValueError(f"horizon_steps must be an integer >= 1, got {self.horizon_steps!r}")
        object.__setattr__(self, "horizon_steps", int(self.horizon_steps))
        names = tuple(self.feature_names)
        if not names or not all(isinstance(n, str) and n for n in names):
            raise ValueError(f"feature_names must be non-empty strings, got {names!r}")
        if len(set(names)) != len(names):
            raise ValueError(f"feature_names must be distinct, got {names!r}")
        object.__setattr__(self, "feature_names", names)
        if self.features_dtype not in FEATURE_DTYPES:
            raise ValueError(
                f"features_dtype must be one of {FEATURE_DTYPES}, got {self.features_dtype!r}"
            )
        if self.format_version != FORMAT_VERSION:
            raise ValueError(
                f"format_version {self.format_version!r} is not supported; this riskmap reads "
                f"format_version {FORMAT_VERSION}"
            )

    def to_json(self) -> dict[str, Any]:
        """The manifest as a JSON object (the content of ``manifest.json``)."""
        return {
            "format_version": self.format_version,
            "split": self.split,
            "dt_s": self.dt_s,
            "horizon_steps": self.horizon_steps,
            "feature_names": list(self.feature_names),
            "features_dtype": self.features_dtype,
            "settings": self.settings,
            "created": self.created,
            "riskmap_version": self.riskmap_version,
        }

    @classmethod
    def from_json(cls, data: Any) -> Manifest:
        """Parse a ``manifest.json`` object; ValueError on missing or bad fields."""
        if not isinstance(data, dict):
            raise ValueError(f"manifest must be a JSON object, got {type(data).__name__}")
        required = ("format_version", "split", "dt_s", "horizon_steps", "feature_names")
        missing = [k for k in (*required, "settings") if k not in data]
        if missing:
            raise ValueError(f"manifest lacks the fields {missing}")
        return cls(
            split=data["split"],
            settings=data["settings"],
            dt_s=data["dt_s"],
            horizon_steps=data["horizon_steps"],
            feature_names=tuple(data["feature_names"]),
            features_dtype=data.get("features_dtype", "float16"),
            format_version=data["format_version"],
            created=str(data.get("created", "")),
            riskmap_version=str(data.get("riskmap_version", "")),
        )

    def differences(self, other: Manifest) -> list[str]:
        """Human-readable lines ``field: here=... other=...`` for each compared field that differs
        (settings compared key by key)."""
        lines: list[str] = []
        mine, theirs = self.to_json(), other.to_json()
        for name in self.COMPARED:
            if name == "settings":
                lines.extend(_dict_differences(mine[name], theirs[name], "settings"))
            elif mine[name] != theirs[name]:
                lines.append(f"{name}: {mine[name]!r} vs {theirs[name]!r}")
        return lines


def canonical_json(value: Any, name: str) -> Any:
    """``value`` after a JSON round trip (tuples become lists), so it compares like its file.

    Raises ValueError naming ``name`` if it is not plain JSON (or holds NaN / inf).
    """
    try:
        return json.loads(json.dumps(value, allow_nan=False, sort_keys=True))
    except (TypeError, ValueError) as error:
        raise ValueError(
            f"{name} must be plain JSON (dicts with str keys, lists, str, finite numbers, bool, "
            f"None): {error}"
        ) from error


def _dict_differences(a: Any, b: Any, path: str) -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        lines: list[str] = []
        for key in sorted(set(a) | set(b)):
            here = f"{path}.{key}"
            if key not in a:
                lines.append(f"{here}: (absent) vs {b[key]!r}")
            elif key not in b:
                lines.append(f"{here}: {a[key]!r} vs (absent)")
            else:
                lines.extend(_dict_differences(a[key], b[key], here))
        return lines
    return [] if a == b else [f"{path}: {a!r} vs {b!r}"]


def read_manifest(root: str | Path) -> Manifest:
    """The manifest of the split folder ``root``; ValueError naming the folder or file if it is
    missing or damaged."""
    root = Path(root)
    if not root.is_dir():
        raise ValueError(f"dataset folder {str(root)!r} does not exist or is not a folder")
    path = root / MANIFEST_FILE
    if not path.is_file():
        raise ValueError(
            f"{str(path)!r} is missing: {str(root)!r} is not a riskmap dataset split folder"
        )
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return Manifest.from_json(data)
    except (OSError, UnicodeDecodeError, ValueError, TypeError) as error:
        raise ValueError(f"manifest {str(path)!r} is damaged or unsupported: {error}") from error
