"""Check every sample of a split folder before it is summarized or trained on.

``validate_split(root)`` reads each sample (and its truth file, if the split has them) and lists
what is wrong with it: a file that does not load (CRC error, truncated or tampered ``.npz``,
non-finite features, shapes that disagree with the grid: ``load_sample`` refuses these), feature
names or a horizon other than the manifest's, and an expert off its map. ``check_split(root)``
raises one ValueError listing them. ``riskmap dataset stats`` calls it, so a damaged split never
gets a healthy summary; ``DrivingDataset`` refuses an expert off its map when the sample is read.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from riskmap.data.format import (
    TRUTH_DIR,
    list_sample_ids,
    load_sample,
    load_truth,
    read_manifest,
    sample_path,
    truth_path,
)
from riskmap.grid import GridSpec

LISTED_PROBLEMS = 10
"""Problems ``check_split`` spells out (the rest are counted)."""


@dataclass(frozen=True)
class SampleProblem:
    """One thing wrong with one file of a split."""

    path: str
    """The sample (or truth) file."""
    problem: str
    """What is wrong, in words."""


def expert_off_map(expert: np.ndarray, grid: GridSpec) -> str | None:
    """Why an expert path is off its map, or None when it is on it.

    expert: [T, 5] (x [m], y [m], yaw, v, delta) in the frame of ``grid``. The path starts where
    the map was made, so its first state must lie in a cell of the grid (the planner starts
    there; the rest may leave the map).
    """
    start = np.asarray(expert[0, :2], dtype=np.float64)
    if bool(grid.contains(start)):
        return None
    x0, x1, y0, y1 = grid.extent
    return (
        f"its expert starts at ({start[0]:.6g}, {start[1]:.6g}) m, outside its map "
        f"x in [{x0:.6g}, {x1:.6g}), y in [{y0:.6g}, {y1:.6g}) m"
    )


def validate_split(root: str | Path) -> list[SampleProblem]:
    """Every problem of every sample of split folder ``root`` (empty: all samples are sound).

    ValueError naming the manifest if the folder is not a split (that is not a per-sample
    problem). Reads every sample in full: as slow as one pass over the data.
    """
    root = Path(root)
    manifest = read_manifest(root)
    has_truth = (root / TRUTH_DIR).is_dir()
    problems: list[SampleProblem] = []
    for sample_id in list_sample_ids(root):
        path = sample_path(root, sample_id)
        try:
            sample = load_sample(path)
        except ValueError as error:
            problems.append(SampleProblem(str(path), str(error)))
            continue
        if sample.feature_names != manifest.feature_names:
            problems.append(
                SampleProblem(
                    str(path),
                    f"feature_names {list(sample.feature_names)}; the manifest says "
                    f"{list(manifest.feature_names)}",
                )
            )
        if sample.horizon_steps != manifest.horizon_steps:
            problems.append(
                SampleProblem(
                    str(path),
                    f"{sample.horizon_steps} expert states; the manifest says horizon_steps = "
                    f"{manifest.horizon_steps}",
                )
            )
        off = expert_off_map(sample.expert, sample.grid)
        if off is not None:
            problems.append(SampleProblem(str(path), off))
        if has_truth:
            truth_file = truth_path(root, sample_id)
            try:
                truth = load_truth(truth_file)
            except ValueError as error:
                problems.append(SampleProblem(str(truth_file), str(error)))
                continue
            if truth.cost.shape != sample.grid.shape:
                problems.append(
                    SampleProblem(
                        str(truth_file),
                        f"over {truth.cost.shape} cells; its sample's grid is {sample.grid.shape}",
                    )
                )
    return problems


def check_split(root: str | Path) -> None:
    """ValueError listing the problems ``validate_split`` finds (none: returns)."""
    problems = validate_split(root)
    if not problems:
        return
    files = len({p.path for p in problems})
    lines = [f"  {p.path}: {p.problem}" for p in problems[:LISTED_PROBLEMS]]
    if len(problems) > LISTED_PROBLEMS:
        lines.append(f"  ... and {len(problems) - LISTED_PROBLEMS} more")
    raise ValueError(
        f"split {str(root)!r} has {len(problems)} problems in {files} files; fix or delete them "
        f"(and rerun the producer) before using it:\n" + "\n".join(lines)
    )


__all__ = ["LISTED_PROBLEMS", "SampleProblem", "check_split", "expert_off_map", "validate_split"]
