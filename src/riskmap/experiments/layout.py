"""The folder of one experiment (``riskmap demo``, ``riskmap reproduce``): where each stage
writes, defined once (the pipeline fills it, ``riskmap report`` reads it)::

    OUT/data/train, OUT/data/test        dataset splits (riskmap simulate)
    OUT/data/val                         a small validation split of other worlds (train --val-data)
    OUT/runs/<model>[-seed<s>]/          IRL run folders (seed 0 has no suffix), with evaluations
    OUT/runs/<model>_vi/                 the value-iteration baseline (Table II)
    OUT/baselines/                       zero, occupancy, oracle and supervised evaluations
    OUT/navigation/nav_*.json            closed-loop drives (riskmap navigate), one per method
    OUT/tables/                          Tables I, II (table.md/json) and III (nav_table.json)
    OUT/report/index.html                the report
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from riskmap.costmaps.run_folder import RunFolder


@dataclass(frozen=True)
class ExperimentLayout:
    """The paths of an experiment folder."""

    root: Path
    """The experiment's folder (``--out``)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    @property
    def data(self) -> Path:
        return self.root / "data"

    @property
    def train(self) -> Path:
        """The training split."""
        return self.data / "train"

    @property
    def test(self) -> Path:
        """The test split (odd world seeds)."""
        return self.data / "test"

    @property
    def val(self) -> Path:
        """The validation split (held-out worlds at another dataset seed)."""
        return self.data / "val"

    @property
    def runs(self) -> Path:
        return self.root / "runs"

    @property
    def baselines(self) -> Path:
        return self.root / "baselines"

    @property
    def navigation(self) -> Path:
        return self.root / "navigation"

    @property
    def tables(self) -> Path:
        return self.root / "tables"

    @property
    def report(self) -> Path:
        return self.root / "report"

    @property
    def report_page(self) -> Path:
        return self.report / "index.html"

    def run(self, model: str, seed: int = 0) -> RunFolder:
        """An IRL run: ``runs/<model>``, plus ``-seed<s>`` for seeds other than 0."""
        return RunFolder(self.runs / run_name(model, seed))

    def vi_run(self, model: str) -> RunFolder:
        """The value-iteration baseline run of ``model``."""
        return RunFolder(self.runs / f"{model}_vi")


def run_name(model: str, seed: int) -> str:
    """A run's folder name under OUT/runs: the model, plus ``-seed<s>`` for seeds other than 0."""
    return model if seed == 0 else f"{model}-seed{seed}"


__all__ = ["ExperimentLayout", "run_name"]
