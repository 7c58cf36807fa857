"""The whole experiment as a list of `riskmap` commands: `riskmap demo` and `riskmap reproduce`.

A ``PipelinePlan`` says how big each stage is; ``pipeline_steps(plan, out)`` turns it into the
exact argv lists a user would type, and ``run_pipeline`` runs them in order through
``riskmap.cli.main``. Rerunning resumes: ``simulate`` and ``train --resume`` continue where they
stopped, a navigation result already written is kept (its JSON is written atomically, so one
that exists is whole), and the cheap steps (evaluate, tables, report) are recomputed.

The folder it fills (``riskmap report`` reads the same layout)::

    OUT/data/train, OUT/data/test        dataset splits (riskmap simulate)
    OUT/data/val                         a small validation split of other worlds (train --val-data)
    OUT/runs/<model>[-seed<s>]/          IRL runs (seed 0 has no suffix), with their evaluations
    OUT/runs/<model>_vi/                 the value-iteration baseline (Table II)
    OUT/baselines/                       zero, occupancy, oracle and supervised evaluations
    OUT/navigation/nav_*.json            closed-loop drives (riskmap navigate), one per method
    OUT/tables/                          Tables I, II (table.md/json) and III (nav_table.json)
    OUT/report/index.html                the report
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

NAV_NUS: tuple[float, ...] = (-0.9, 0.0, 0.9)
"""Risk levels the learned costmap drives the courses at in the demo (the paper's Table III)."""
PAPER_NAV_NUS: tuple[float, ...] = (-0.9, -0.5, 0.0, 0.5, 0.9)
"""Risk levels of ``riskmap reproduce`` (two more, so a trend over nu can be read course by
course)."""
NAV_CONTROLS: tuple[str, ...] = ("zero", "occupancy", "occupancy_fixed", "oracle")
"""Methods every course is driven with beside the learned costmap: the all-zero costmap (the
floor), both occupancy baselines, and the oracle (the ceiling)."""

VAL_SEED = 1
"""Dataset seed of the validation split: a held-out ("test" kind, odd world seeds) split at
another seed than the test split's 0, so its worlds are neither training nor test worlds."""

BASELINES: tuple[str, ...] = ("zero", "occupancy", "occupancy_fixed", "oracle", "supervised")
"""``evaluate --method`` rows beside the learned runs: the zero floor, both occupancy baselines,
the oracle, and the supervised ceiling (fit on the training split's truth)."""


@dataclass(frozen=True)
class PipelinePlan:
    """The size of every stage of one experiment."""

    data_preset: str
    """``riskmap simulate --preset`` for every split."""
    val_driving_s: float
    """Driving time of the validation split [s] (``simulate --driving-s``): a few samples."""
    models: tuple[str, ...]
    """Approximators trained by IRL (Table I rows)."""
    train_seeds: tuple[int, ...]
    """Training seeds per approximator (Table I's spread)."""
    epochs: int
    """IRL epochs per run."""
    ensemble: int
    """Ensemble members E."""
    vi_model: str
    """Approximator of the value-iteration baseline run (Table II)."""
    vi_epochs: int
    """Epochs of the value-iteration baseline (it is slow; one epoch times it)."""
    nav_preset: str
    """``riskmap navigate --preset``."""
    nav_model: str
    """The approximator (its seed-0 run) that drives the course at each of ``NAV_NUS``."""
    course_seeds: tuple[int, ...]
    """Held-out worlds (odd seeds) with one course each; every method drives every one, so
    Table III compares methods course by course."""
    nav_nus: tuple[float, ...] = NAV_NUS
    """Risk levels the learned costmap drives each course at."""


PLANS: dict[str, PipelinePlan] = {
    "tiny": PipelinePlan(
        data_preset="tiny",
        val_driving_s=8.0,
        models=("resnet_sigmoid", "linear"),
        train_seeds=(0,),
        epochs=2,
        ensemble=4,
        vi_model="resnet_sigmoid",
        vi_epochs=1,
        nav_preset="tiny",
        nav_model="resnet_sigmoid",
        course_seeds=(1,),
    ),
    "demo": PipelinePlan(
        data_preset="demo",
        val_driving_s=20.0,
        models=("resnet_sigmoid", "linear"),
        train_seeds=(0,),
        epochs=5,
        ensemble=16,
        vi_model="resnet_sigmoid",
        vi_epochs=1,
        nav_preset="demo",
        nav_model="resnet_sigmoid",
        course_seeds=(1, 3, 5, 7),
    ),
    "paper": PipelinePlan(
        data_preset="paper",
        val_driving_s=120.0,
        models=("linear", "linear_sigmoid", "resnet", "resnet_sigmoid"),
        train_seeds=(0, 1, 2),
        epochs=10,
        ensemble=16,
        vi_model="resnet_sigmoid",
        vi_epochs=1,
        nav_preset="default",
        nav_model="resnet_sigmoid",
        course_seeds=(1, 3, 5, 7, 9, 11, 13, 15, 17, 19),
        nav_nus=PAPER_NAV_NUS,
    ),
}
"""``riskmap demo --preset tiny|demo`` and ``riskmap reproduce --preset paper``."""


def run_name(model: str, seed: int) -> str:
    """A run's folder name under OUT/runs: the model, plus ``-seed<s>`` for seeds other than 0."""
    return model if seed == 0 else f"{model}-seed{seed}"


def pipeline_steps(plan: PipelinePlan, out: Path) -> list[list[str]]:
    """Every `riskmap` command of the experiment, in order (argv lists without ``riskmap``)."""
    data, runs, baselines = out / "data", out / "runs", out / "baselines"
    train, test, navigation = data / "train", data / "test", out / "navigation"
    val = data / "val"
    size = ["--ensemble", str(plan.ensemble), "--val-data", str(val), "--resume"]
    learned = [
        (model, seed, runs / run_name(model, seed))
        for model in plan.models
        for seed in plan.train_seeds
    ]
    vi_run = runs / f"{plan.vi_model}_vi"
    steps: list[list[str]] = [
        ["simulate", "--out", str(train), "--preset", plan.data_preset],
        ["simulate", "--out", str(test), "--preset", plan.data_preset, "--split", "test"],
        [
            *("simulate", "--out", str(val), "--preset", plan.data_preset, "--split", "test"),
            *("--seed", str(VAL_SEED), "--driving-s", f"{plan.val_driving_s:g}"),
        ],
        ["dataset", "stats", str(train)],
    ]
    for model, seed, run in learned:
        options = ["--model", model, "--seed", str(seed), "--epochs", str(plan.epochs)]
        steps.append(["train", "--data", str(train), *options, *size, "--out", str(run)])
    options = ["--model", plan.vi_model, "--algo", "vi", "--epochs", str(plan.vi_epochs)]
    steps.append(["train", "--data", str(train), *options, *size, "--out", str(vi_run)])
    steps += [["evaluate", "--run", str(run), "--data", str(test)] for _, _, run in learned]
    for method in BASELINES:
        fit = ["--train", str(train)] if method in ("occupancy", "supervised") else []
        steps.append(
            ["evaluate", "--method", method, "--data", str(test), *fit, "--out", str(baselines)]
        )
    tables = ["table", "--runs", *(str(run) for _, _, run in learned), str(vi_run)]
    steps.append([*tables, str(baselines), "--out", str(out / "tables")])
    steps += _navigation_steps(plan, train, runs / run_name(plan.nav_model, 0), navigation)
    steps.append(["nav-table", str(navigation), "--out", str(out / "tables")])
    steps.append(["report", str(out)])
    return steps


def _navigation_steps(
    plan: PipelinePlan, train: Path, nav_run: Path, navigation: Path
) -> list[list[str]]:
    """One drive per method per course, all on the same course seed and MPPI seed: the zero
    costmap, occupancy (threshold fit on train), occupancy at the authors' fixed 0.5 m, the
    learned run at each of ``plan.nav_nus``, and the oracle."""
    steps = []
    for course in plan.course_seeds:
        common = ["--preset", plan.nav_preset, "--course-seed", str(course), "--seed", "0"]
        common += ["--no-figure", "--out", str(navigation)]
        steps.append(["navigate", "--method", "zero", *common])
        steps.append(["navigate", "--method", "occupancy", "--train", str(train), *common])
        steps.append(["navigate", "--method", "occupancy_fixed", *common])
        for nu in plan.nav_nus:
            steps.append(["navigate", "--run", str(nav_run), "--nu", f"{nu:g}", *common])
        steps.append(["navigate", "--method", "oracle", *common])
    return steps


def navigation_result_path(step: list[str]) -> Path | None:
    """The JSON a ``navigate`` step writes (None for any other step)."""
    from riskmap.eval.navigation import result_filename

    if step[0] != "navigate":
        return None

    def value(flag: str, default: str) -> str:
        return step[step.index(flag) + 1] if flag in step else default

    method, nu = value("--method", "learned"), float(value("--nu", "0"))
    return Path(value("--out", "")) / result_filename(method, nu, int(value("--course-seed", "1")))


def run_pipeline(plan: PipelinePlan, out: Path) -> int:
    """Run ``pipeline_steps`` through ``riskmap.cli.main``; stops at the first failing step."""
    from riskmap.cli import main

    for step in pipeline_steps(plan, out):
        done = navigation_result_path(step)
        if done is not None and done.exists():
            print(f"\n$ riskmap {' '.join(step)}\n(kept: {done} exists)", flush=True)
            continue
        print(f"\n$ riskmap {' '.join(step)}", flush=True)
        code = main(step)
        if code != 0:
            return code
    print(f"\ndone: open {out / 'report' / 'index.html'}")
    return 0
