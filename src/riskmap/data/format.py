"""The riskmap dataset format: one folder per split, one ``.npz`` file per sample.

This module is the one owner of the on-disk layout; ``DatasetWriter`` writes it, ``DrivingDataset``
reads it, and a user with real logs writes the same files (see the README).

Layout of a split folder ``DIR``::

    DIR/manifest.json            what made the split (Manifest); written first, never changed
    DIR/samples/<sample_id>.npz  one sample (Sample): features, expert, pose, grid, ...
    DIR/truth/<sample_id>.npz    its ground truth (Truth), for evaluation only; optional
    DIR/normalization.json       per-channel statistics (training split only; NormalizationStats)

Files whose name starts with ``.`` (the writer's ``.tmp-*`` files) are never samples. A sample's
file is written after its truth file, each atomically (temporary file + rename), so a sample's
presence implies its truth is complete.

Sample ``.npz`` members (all arrays; no pickles):

===============  ======================  ==========================================================
member           dtype [shape]           meaning
===============  ======================  ==========================================================
sample_id        str []                  the file's stem
features         float16 or float32      feature layers, indexed [layer, ix, iy]
                 [C, nx, ny]
feature_names    str [C]                 layer names, in ``features`` order
grid_origin      float64 [2]             GridSpec.origin: world xy of cell (0, 0)'s low corner [m]
grid_resolution  float64 []              GridSpec.resolution [m/cell]
grid_shape       int64 [2]               GridSpec.shape (nx, ny)
expert           float64 [T, 5]          the expert's next T states (x [m], y [m], yaw [rad],
                                         v [m/s], delta [rad]), world frame, every dt_s
pose             float64 [4]             vehicle (x [m], y [m], z [m], yaw [rad]) at map time
time_s           float64 []              time of the map in its source [s]
source           str []                  where it came from ("sim:seed=12", a bag name)
expert_z         float64 [T] (optional)  ground height under each expert state [m, world z]
===============  ======================  ==========================================================

Truth ``.npz`` members: ``cost`` float32 [nx, ny] (finite true traversal cost per cell),
``lethal`` bool [nx, ny] and, optionally, ``terrain`` uint8 [nx, ny] (terrain class ids, names in
``riskmap.sim.config.terrain_class_names``; 255 outside the site), over the sample's grid.
"""

from __future__ import annotations

import json
import math
import re
import tokenize
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, ClassVar, TypeVar

import numpy as np

from riskmap.grid import GridSpec

T_ = TypeVar("T_")

FORMAT_VERSION = 1
"""Version of the layout above; a manifest with another version is refused."""

MANIFEST_FILE = "manifest.json"
"""The split's manifest, in the split folder."""
SAMPLES_DIR = "samples"
"""Folder of the sample files, in the split folder."""
TRUTH_DIR = "truth"
"""Folder of the ground-truth files, in the split folder."""
NORMALIZATION_FILE = "normalization.json"
"""Per-channel statistics of a training split, in the split folder."""
SAMPLE_SUFFIX = ".npz"
"""Suffix of sample and truth files."""

SPLITS: tuple[str, ...] = ("train", "test")
"""The allowed ``Manifest.split`` values."""
FEATURE_DTYPES: tuple[str, ...] = ("float16", "float32")
"""The allowed on-disk dtypes of ``features``."""
STATE_DIM = 5
"""Columns of an expert state: x [m], y [m], yaw [rad], v [m/s], delta [rad]."""
POSE_DIM = 4
"""Entries of a pose: x [m], y [m], z [m], yaw [rad]."""

SAMPLE_ID_PATTERN = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]{0,127}")
"""Allowed sample ids: a file stem of letters, digits, ``_ . -``, not starting with ``.``."""


def check_sample_id(sample_id: Any) -> str:
    """Return ``sample_id`` if it can name a sample file, else raise ValueError."""
    if not isinstance(sample_id, str) or not SAMPLE_ID_PATTERN.fullmatch(sample_id):
        raise ValueError(
            f"sample_id must be 1-128 characters of letters, digits, '_', '.', '-' not starting "
            f"with '.', got {sample_id!r}"
        )
    return sample_id


def _check_finite_array(name: str, array: np.ndarray) -> None:
    if not np.all(np.isfinite(array)):
        bad = int(np.size(array) - np.count_nonzero(np.isfinite(array)))
        raise ValueError(f"{name} must be finite, got {bad} NaN or inf entries")


@dataclass(frozen=True, eq=False)
class Sample:
    """One training sample: a feature map and the expert's driving that followed it."""

    sample_id: str
    """Unique id within its split; the file stem (letters, digits, ``_ . -``)."""
    features: np.ndarray
    """Floating [C, nx, ny] feature layers, indexed [layer, ix, iy]; finite."""
    feature_names: tuple[str, ...]
    """The C layer names, in ``features`` order (``FEATURE_NAMES`` for riskmap's maps)."""
    grid: GridSpec
    """The map's cells; ``grid.shape == features.shape[1:]``."""
    expert: np.ndarray
    """float64 [T, 5] expert states after the map (x [m], y [m], yaw [rad], v [m/s],
    delta [rad]) in the world frame, one every ``Manifest.dt_s`` seconds; finite."""
    pose: np.ndarray
    """float64 [4] vehicle (x [m], y [m], z [m], yaw [rad]) when the map was made."""
    source: str
    """Where the sample came from, e.g. ``"sim:seed=12"`` or a bag name; non-empty."""
    time_s: float
    """Time of the map within its source [s]; finite."""
    expert_z: np.ndarray | None = field(default=None)
    """Optional float64 [T] ground height under each expert state [m, world z]; used for the
    integrated height change of the dataset-difficulty figure."""

    def __post_init__(self) -> None:
        check_sample_id(self.sample_id)
        features = np.asarray(self.features)
        if features.ndim != 3 or not np.issubdtype(features.dtype, np.floating):
            raise ValueError(
                f"features must be a floating array [C, nx, ny], got {features.dtype} "
                f"{list(features.shape)}"
            )
        names = tuple(self.feature_names)
        if not all(isinstance(n, str) and n for n in names) or len(set(names)) != len(names):
            raise ValueError(f"feature_names must be distinct non-empty strings, got {names!r}")
        if len(names) != features.shape[0]:
            raise ValueError(
                f"feature_names has {len(names)} names but features has {features.shape[0]} "
                f"channels (shape {list(features.shape)}); they must agree"
            )
        if not isinstance(self.grid, GridSpec):
            raise ValueError(f"grid must be a GridSpec, got {type(self.grid).__name__}")
        self.grid.check_array(features, "features")
        _check_finite_array("features", features)
        expert = np.asarray(self.expert, dtype=np.float64)
        if expert.ndim != 2 or expert.shape[0] < 1 or expert.shape[1] != STATE_DIM:
            raise ValueError(
                f"expert must be [T, {STATE_DIM}] states (x, y, yaw, v, delta) with T >= 1, "
                f"got shape {list(np.shape(self.expert))}"
            )
        _check_finite_array("expert", expert)
        pose = np.asarray(self.pose, dtype=np.float64)
        if pose.shape != (POSE_DIM,):
            raise ValueError(
                f"pose must be [{POSE_DIM}] (x, y, z, yaw), got shape {list(np.shape(self.pose))}"
            )
        _check_finite_array("pose", pose)
        if not isinstance(self.source, str) or not self.source:
            raise ValueError(f"source must be a non-empty string, got {self.source!r}")
        time_s = float(self.time_s)
        if not math.isfinite(time_s):
            raise ValueError(f"time_s must be finite [s], got {self.time_s!r}")
        expert_z = None
        if self.expert_z is not None:
            expert_z = np.asarray(self.expert_z, dtype=np.float64)
            if expert_z.shape != (expert.shape[0],):
                raise ValueError(
                    f"expert_z must be [T] = [{expert.shape[0]}] heights (one per expert state), "
                    f"got shape {list(np.shape(self.expert_z))}"
                )
            _check_finite_array("expert_z", expert_z)
        object.__setattr__(self, "features", features)
        object.__setattr__(self, "feature_names", names)
        object.__setattr__(self, "expert", expert)
        object.__setattr__(self, "pose", pose)
        object.__setattr__(self, "time_s", time_s)
        object.__setattr__(self, "expert_z", expert_z)

    @property
    def horizon_steps(self) -> int:
        """T, the number of expert states."""
        return int(self.expert.shape[0])


@dataclass(frozen=True, eq=False)
class Truth:
    """The hidden ground truth over a sample's cells; for evaluation only, stored apart."""

    cost: np.ndarray
    """float32 [nx, ny] true traversal cost per cell (dimensionless); finite."""
    lethal: np.ndarray
    """bool [nx, ny]: cells the vehicle must never enter."""
    terrain: np.ndarray | None = None
    """uint8 [nx, ny] terrain class id per cell, or None (splits written before it existed)."""

    def __post_init__(self) -> None:
        cost = np.asarray(self.cost)
        if cost.ndim != 2 or not np.issubdtype(cost.dtype, np.floating):
            raise ValueError(
                f"cost must be a floating array [nx, ny], got {cost.dtype} {list(cost.shape)}"
            )
        _check_finite_array("cost", cost)
        lethal = np.asarray(self.lethal)
        if lethal.dtype != np.bool_ or lethal.shape != cost.shape:
            raise ValueError(
                f"lethal must be a bool array of cost's shape {list(cost.shape)}, got "
                f"{lethal.dtype} {list(lethal.shape)}"
            )
        object.__setattr__(self, "cost", cost.astype(np.float32, copy=False))
        object.__setattr__(self, "lethal", lethal)
        if self.terrain is not None:
            terrain = np.asarray(self.terrain)
            if terrain.dtype != np.uint8 or terrain.shape != cost.shape:
                raise ValueError(
                    f"terrain must be a uint8 array of cost's shape {list(cost.shape)}, got "
                    f"{terrain.dtype} {list(terrain.shape)}"
                )


# --- the manifest -------------------------------------------------------------------------------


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


# --- sample and truth files ---------------------------------------------------------------------


def sample_path(root: str | Path, sample_id: str) -> Path:
    """Path of sample ``sample_id``'s file in split folder ``root``."""
    return Path(root) / SAMPLES_DIR / f"{check_sample_id(sample_id)}{SAMPLE_SUFFIX}"


def truth_path(root: str | Path, sample_id: str) -> Path:
    """Path of sample ``sample_id``'s ground-truth file in split folder ``root``."""
    return Path(root) / TRUTH_DIR / f"{check_sample_id(sample_id)}{SAMPLE_SUFFIX}"


def list_sample_ids(root: str | Path) -> list[str]:
    """Sorted ids of the complete samples in split folder ``root`` (temporary files excluded)."""
    folder = Path(root) / SAMPLES_DIR
    if not folder.is_dir():
        return []
    ids = [
        p.name[: -len(SAMPLE_SUFFIX)]
        for p in folder.iterdir()
        if p.name.endswith(SAMPLE_SUFFIX) and not p.name.startswith(".") and p.is_file()
    ]
    return sorted(i for i in ids if SAMPLE_ID_PATTERN.fullmatch(i))


def save_sample(file: IO[bytes], sample: Sample, features_dtype: str = "float16") -> None:
    """Write ``sample`` as a compressed ``.npz`` to the open binary ``file``.

    features_dtype: ``"float16"`` or ``"float32"``; float16 refuses values beyond its range
    (|x| > 65504) rather than storing inf.
    """
    if features_dtype not in FEATURE_DTYPES:
        raise ValueError(f"features_dtype must be one of {FEATURE_DTYPES}, got {features_dtype!r}")
    dtype = np.dtype(features_dtype)
    limit = float(np.finfo(dtype).max)
    peak = float(np.max(np.abs(sample.features))) if sample.features.size else 0.0
    if peak > limit:
        raise ValueError(
            f"features of sample {sample.sample_id!r} reach |x| = {peak:.6g}, beyond "
            f"{features_dtype}'s range {limit:.6g}; use features_dtype='float32'"
        )
    arrays: dict[str, np.ndarray] = {
        "sample_id": np.asarray(sample.sample_id),
        "features": sample.features.astype(dtype),
        "feature_names": np.asarray(sample.feature_names, dtype=np.str_),
        "grid_origin": np.asarray(sample.grid.origin, dtype=np.float64),
        "grid_resolution": np.asarray(sample.grid.resolution, dtype=np.float64),
        "grid_shape": np.asarray(sample.grid.shape, dtype=np.int64),
        "expert": sample.expert,
        "pose": sample.pose,
        "time_s": np.asarray(sample.time_s, dtype=np.float64),
        "source": np.asarray(sample.source),
    }
    if sample.expert_z is not None:
        arrays["expert_z"] = sample.expert_z
    np.savez_compressed(file, allow_pickle=False, **arrays)


def save_truth(file: IO[bytes], truth: Truth) -> None:
    """Write ``truth`` as a compressed ``.npz`` to the open binary ``file``."""
    extra = {} if truth.terrain is None else {"terrain": truth.terrain}
    np.savez_compressed(file, allow_pickle=False, cost=truth.cost, lethal=truth.lethal, **extra)


_READ_ERRORS = (
    OSError,
    EOFError,
    ValueError,
    KeyError,
    TypeError,
    zipfile.BadZipFile,
    zlib.error,
    SyntaxError,  # a damaged .npy header (NumPy parses it with tokenize and ast.literal_eval)
    tokenize.TokenError,
    OverflowError,
    MemoryError,  # a damaged shape asking for a huge array
)
"""What a missing, truncated or tampered ``.npz`` raises inside NumPy and zipfile (byte-flip
fuzzing in ``tests/fuzz/test_fuzz_reader.py`` found the last four)."""


def load_sample(path: str | Path) -> Sample:
    """Read the sample file ``path``; ValueError naming the file if it is missing or damaged.

    The features come back as float32 whatever their on-disk dtype.
    """
    return _read_sample_file(path, lambda npz, path: _sample_from_npz(npz, path))


def load_sample_info(path: str | Path) -> dict[str, Any]:
    """The small members of sample file ``path``, without decompressing its features (fast).

    Returns ``sample_id`` (str), ``source`` (str), ``time_s`` (float), ``grid`` (GridSpec),
    ``pose`` float64 [4], ``expert`` float64 [T, 5] and ``expert_z`` (float64 [T] or None).
    ValueError naming the file if it is missing or damaged.
    """

    def read(npz: Any, path: Path) -> dict[str, Any]:
        expert = np.asarray(npz["expert"], dtype=np.float64)
        if expert.ndim != 2 or expert.shape[1] != STATE_DIM:
            raise ValueError(f"expert must be [T, {STATE_DIM}], got {list(expert.shape)}")
        expert_z = np.asarray(npz["expert_z"], np.float64) if "expert_z" in npz.files else None
        return {
            "sample_id": str(npz["sample_id"]),
            "source": str(npz["source"]),
            "time_s": float(npz["time_s"]),
            "grid": _grid_from_npz(npz),
            "pose": np.asarray(npz["pose"], dtype=np.float64),
            "expert": expert,
            "expert_z": expert_z,
        }

    return _read_sample_file(path, read)


def _grid_from_npz(npz: Any) -> GridSpec:
    return GridSpec(
        origin=tuple(npz["grid_origin"].tolist()),
        resolution=float(npz["grid_resolution"]),
        shape=tuple(npz["grid_shape"].tolist()),
    )


def _sample_from_npz(npz: Any, path: Path) -> Sample:
    sample = Sample(
        sample_id=str(npz["sample_id"]),
        features=npz["features"].astype(np.float32),
        feature_names=tuple(str(n) for n in npz["feature_names"]),
        grid=_grid_from_npz(npz),
        expert=npz["expert"],
        pose=npz["pose"],
        source=str(npz["source"]),
        time_s=float(npz["time_s"]),
        expert_z=npz["expert_z"] if "expert_z" in npz.files else None,
    )
    if path.name != f"{sample.sample_id}{SAMPLE_SUFFIX}":
        raise ValueError(
            f"it holds sample_id {sample.sample_id!r}; the file must be named "
            f"{sample.sample_id}{SAMPLE_SUFFIX}"
        )
    return sample


def _read_sample_file(path: str | Path, read: Callable[[Any, Path], T_]) -> T_:
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"sample file {str(path)!r} does not exist")
    try:
        with np.load(path, allow_pickle=False) as npz:
            return read(npz, path)
    except _READ_ERRORS as error:
        raise ValueError(
            f"sample file {str(path)!r} is damaged or truncated ({type(error).__name__}: "
            f"{error}); delete it and rerun the producer to rewrite it"
        ) from error


def load_truth(path: str | Path) -> Truth:
    """Read the ground-truth file ``path``; ValueError naming the file if missing or damaged."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"truth file {str(path)!r} does not exist")
    try:
        with np.load(path, allow_pickle=False) as npz:
            terrain = npz["terrain"] if "terrain" in npz.files else None
            return Truth(cost=npz["cost"], lethal=npz["lethal"], terrain=terrain)
    except _READ_ERRORS as error:
        raise ValueError(
            f"truth file {str(path)!r} is damaged or truncated ({type(error).__name__}: "
            f"{error}); delete it and its sample file and rerun the producer"
        ) from error
