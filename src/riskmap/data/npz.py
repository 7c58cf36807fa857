"""Reading and writing a split's ``.npz`` files: ``save_sample`` / ``load_sample`` (and the
fast ``load_sample_info``), ``save_truth`` / ``load_truth``. No pickles; a damaged file raises
ValueError naming it (``riskmap.data.format`` lists the members)."""

from __future__ import annotations

import tokenize
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any, TypeVar

import numpy as np

from riskmap.data.item import SampleInfo
from riskmap.data.layout import FEATURE_DTYPES, SAMPLE_SUFFIX, STATE_DIM
from riskmap.data.sample import Sample, Truth
from riskmap.grid import GridSpec

T_ = TypeVar("T_")

ZIP_LEVEL = 1
"""zlib level of the members of a sample's and a truth's ``.npz`` [1-9]: 1, the fastest. NumPy's
``savez_compressed`` (level 6) took twice the CPU time for files about 7% smaller (measured on
paper-preset samples, issue 18); any level reads back the same arrays."""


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
    _savez(file, arrays)


def save_truth(file: IO[bytes], truth: Truth) -> None:
    """Write ``truth`` as a compressed ``.npz`` to the open binary ``file``."""
    extra = {} if truth.terrain is None else {"terrain": truth.terrain}
    _savez(file, {"cost": truth.cost, "lethal": truth.lethal, **extra})


def _savez(file: IO[bytes], arrays: dict[str, np.ndarray]) -> None:
    """``np.savez_compressed(file, allow_pickle=False, **arrays)`` at zlib level ``ZIP_LEVEL``:
    the same members (name.npy, NumPy's format), the same arrays on reading."""
    with zipfile.ZipFile(
        file, mode="w", compression=zipfile.ZIP_DEFLATED, allowZip64=True, compresslevel=ZIP_LEVEL
    ) as archive:
        for name, value in arrays.items():
            with archive.open(name + ".npy", mode="w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)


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


def load_sample_info(path: str | Path) -> SampleInfo:
    """The small members of sample file ``path``, without decompressing its features (fast).

    Returns a ``SampleInfo``: ``sample_id``, ``source``, ``time_s``, ``grid``, ``pose`` float64
    [4], ``expert`` float64 [T, 5] and ``expert_z`` (float64 [T] or None). ValueError naming the
    file if it is missing or damaged.
    """

    def read(npz: Any, path: Path) -> SampleInfo:
        expert = np.asarray(npz["expert"], dtype=np.float64)
        if expert.ndim != 2 or expert.shape[1] != STATE_DIM:
            raise ValueError(f"expert must be [T, {STATE_DIM}], got {list(expert.shape)}")
        expert_z = np.asarray(npz["expert_z"], np.float64) if "expert_z" in npz.files else None
        return SampleInfo(
            sample_id=str(npz["sample_id"]),
            source=str(npz["source"]),
            time_s=float(npz["time_s"]),
            grid=_grid_from_npz(npz),
            pose=np.asarray(npz["pose"], dtype=np.float64),
            expert=expert,
            expert_z=expert_z,
        )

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
