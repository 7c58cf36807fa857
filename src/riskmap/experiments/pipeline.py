"""The whole experiment as library calls: `riskmap demo` and `riskmap reproduce`.

A ``PipelinePlan`` says how big each stage is; ``plan_steps(plan, out, edge)`` turns it into
``Step``s, each a library call (``simulate_split``, ``train_run``, ``evaluate_method``,
``write_tables``, ``navigate_course``, ``write_nav_table``) with the `riskmap` command it equals
(``Step.argv``, shown in the log; ``pipeline_steps`` lists them). ``run_pipeline`` runs them in
order, the steps that do not depend on each other (trainings, evaluations, drives) at once on
the workers (``riskmap.experiments.steps``). Rerunning resumes: simulate and train continue
where they stopped, a navigation result already written is kept (its JSON is written
atomically, so one that exists is whole), and the cheap steps (evaluate, tables, report) are
recomputed.

What lies above this stage (the dataset summary and the report draw figures) comes in through
``PipelineEdge``, which the CLI supplies. The folder it fills is ``ExperimentLayout``'s.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol

from riskmap.experiments.layout import ExperimentLayout, run_name
from riskmap.experiments.nav_steps import navigation_steps
from riskmap.experiments.steps import Step, printed, run_steps
from riskmap.parallel import Fanout, FanoutConfig

NAV_NUS: tuple[float, ...] = (-0.9, 0.0, 0.9)
"""Risk levels the learned costmap drives the courses at in the demo (the paper's Table III)."""
PAPER_NAV_NUS: tuple[float, ...] = (-0.9, -0.5, 0.0, 0.5, 0.9)
"""Risk levels of ``riskmap reproduce`` (two more, so a trend over nu can be read course by
course)."""
NAV_CONTROLS: tuple[str, ...] = ("zero", "occupancy", "occupancy_fixed", "oracle")
"""Methods every course is driven with beside the learned costmap: the all-zero costmap (the
floor), both occupancy baselines, and the oracle (the ceiling)."""

TRAIN_THREADS = 1
"""torch and numba threads of every training step (``riskmap train --threads 1``), wherever it
runs: a run's weights depend on its thread count (torch sums in another order; measured: the
demo's resnet_sigmoid at 1 and 2 threads differs in its first epoch's mismatch, 0.763290 vs
0.763255), so one fixed count keeps a plan's results the same with one worker or several and
whatever runs beside it, and two trainings share two cores without oversubscribing them."""

VAL_SEED = 1
"""Dataset seed of the validation split: a held-out ("test" kind, odd world seeds) split at
another seed than the test split's 0, so its worlds are neither training nor test worlds."""

BASELINES: tuple[str, ...] = ("zero", "occupancy", "occupancy_fixed", "oracle", "supervised")
"""``evaluate --method`` rows beside the learned runs: the zero floor, both occupancy baselines,
the oracle, and the supervised ceiling (fit on the training split's truth)."""


@dataclass(frozen=True)
class ModelTraining:
    """How a plan trains one approximator by IRL (``riskmap train`` flags)."""

    epochs: int
    """IRL epochs per run (``--epochs``)."""
    ensemble: int
    """Ensemble members E (``--ensemble``)."""
    learning_rate: float = 1e-3
    """Adam's step size (``--lr``; ``TrainConfig``'s default 1e-3)."""

    def __post_init__(self) -> None:
        if not (self.epochs >= 1 and self.ensemble >= 1 and self.learning_rate > 0):
            raise ValueError(
                f"ModelTraining needs epochs >= 1, ensemble >= 1 and learning_rate > 0, got "
                f"{self.epochs}, {self.ensemble}, {self.learning_rate}"
            )


DEFAULT_TRAINING = ModelTraining(epochs=5, ensemble=16)
"""The demo's training of a resnet kind: E 16 (the CVaR fusion of Table III), 5 epochs."""
CONFIGURATION_C = ModelTraining(epochs=24, ensemble=4, learning_rate=1e-2)
"""The linear model's training where it beats the zero costmap held out (README, Table I:
"configuration C"): E 4 (each member takes a quarter of the steps), lr 1e-2, 24 epochs."""
PAPER_LINEAR = ModelTraining(epochs=10, ensemble=4, learning_rate=1e-2)
"""Configuration C's members and step size at the paper plan's 10 epochs: its hour of data
(about 2 500 windows) gives each member about 9x the steps C was measured with at 24 epochs
(119 windows), and 24 epochs would take about 45 min a seed here (not measured held out)."""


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
    training: Mapping[str, ModelTraining]
    """How each approximator of ``models`` and ``vi_model`` is trained (the value-iteration
    run takes its ensemble and learning rate, with ``vi_epochs``)."""
    vi_model: str
    """Approximator of the value-iteration baseline run (Table II)."""
    vi_epochs: int
    """Epochs of the value-iteration baseline (it is slow; it is only timed, for Table II,
    which leaves out the first epoch, the one that compiles, where there are more)."""
    nav_preset: str
    """``riskmap navigate --preset``."""
    nav_model: str
    """The approximator (its seed-0 run) that drives the course at each of ``NAV_NUS``."""
    course_seeds: tuple[int, ...]
    """Held-out worlds (odd seeds) with one course each; every method drives every one, so
    Table III compares methods course by course."""
    vi_samples: int | None = None
    """Samples each value-iteration epoch trains on (``train --samples_per_epoch``; None: the
    whole split): Table II reports its time per sample, which a few dozen measure (about 0.4 s
    each here, one thread)."""
    nav_nus: tuple[float, ...] = NAV_NUS
    """Risk levels the learned costmap drives each course at."""
    sighted_expert: bool = False
    """Simulate every split with the sighted expert (``simulate --expert.sighted true``,
    ``ExpertConfig.sighted``): it decides on what the sample's map holds, so the windows say
    what the features show (README, "The simulated world and its expert")."""
    cost_per_metre: bool = False
    """Table I's solves (every evaluate step: learned runs and ``BASELINES`` alike) pay the
    costmap per metre (``evaluate --mppi.cost_per_metre true``), as the expert prices its
    route; training and the drives keep their planners."""

    def __post_init__(self) -> None:
        missing = [m for m in (*self.models, self.vi_model) if m not in self.training]
        if missing:
            raise ValueError(
                f"training must name every model and vi_model, missing {missing}; "
                f"given {sorted(self.training)}"
            )


VI_SAMPLES = 24
"""Samples per epoch of the demo's and the paper plan's value-iteration run: two batches, timed
in its second epoch (the first compiles); before, one epoch over the whole split (182 samples,
66 s of the demo's 20 min 39 s, compiling included)."""

PAPER_RESNET_ROWS: tuple[str, ...] = ("linear_sigmoid", "resnet", "resnet_sigmoid")
"""The paper plan's approximators trained like the demo's resnet (E 16, lr 1e-3), 10 epochs:
configuration C was measured on ``linear`` only."""

PLANS: dict[str, PipelinePlan] = {
    "tiny": PipelinePlan(
        data_preset="tiny",
        val_driving_s=8.0,
        models=("resnet_sigmoid", "linear"),
        train_seeds=(0,),
        training={
            "resnet_sigmoid": ModelTraining(epochs=2, ensemble=4),
            "linear": ModelTraining(epochs=2, ensemble=4, learning_rate=1e-2),
        },
        vi_model="resnet_sigmoid",
        vi_epochs=1,
        nav_preset="tiny",
        nav_model="resnet_sigmoid",
        course_seeds=(1,),
        sighted_expert=True,
        cost_per_metre=True,
    ),
    "demo": PipelinePlan(
        data_preset="demo",
        val_driving_s=20.0,
        models=("resnet_sigmoid", "linear"),
        train_seeds=(0,),
        training={"resnet_sigmoid": DEFAULT_TRAINING, "linear": CONFIGURATION_C},
        vi_model="resnet_sigmoid",
        vi_epochs=2,
        vi_samples=VI_SAMPLES,
        nav_preset="demo",
        nav_model="resnet_sigmoid",
        course_seeds=(1, 3, 5, 7),
        sighted_expert=True,
        cost_per_metre=True,
    ),
    "paper": PipelinePlan(
        data_preset="paper",
        val_driving_s=120.0,
        models=("linear", "linear_sigmoid", "resnet", "resnet_sigmoid"),
        train_seeds=(0, 1, 2),
        training={
            "linear": PAPER_LINEAR,
            **{m: ModelTraining(epochs=10, ensemble=16) for m in PAPER_RESNET_ROWS},
        },
        vi_model="resnet_sigmoid",
        vi_epochs=2,
        vi_samples=VI_SAMPLES,
        nav_preset="default",
        nav_model="resnet_sigmoid",
        course_seeds=(1, 3, 5, 7, 9, 11, 13, 15, 17, 19),
        nav_nus=PAPER_NAV_NUS,
        sighted_expert=True,
        cost_per_metre=True,
    ),
}
"""``riskmap demo --preset tiny|demo`` and ``riskmap reproduce --preset paper``."""


class PipelineEdge(Protocol):
    """What the pipeline needs from the stages above it (the CLI supplies it)."""

    train_progress: Any
    """A ``riskmap.irl.TrainProgress`` for the training steps, or None."""

    def announce(self, step: Step, kept: bool) -> None:
        """Step ``step`` begins (``kept``: it is skipped, its result exists)."""

    def dataset_stats(self, split: Path, cost_per_metre: bool = False) -> None:
        """Summarize a training split (``riskmap dataset stats``; ``cost_per_metre``: its
        headroom planned per metre, as the plan's Table I)."""

    def report(self, root: Path) -> Path:
        """Write the HTML report of the experiment folder; returns its path."""

    def show(self, text: str) -> None:
        """Show what a step printed where it ran (the dataset summary, perhaps in a worker)."""


def plan_steps(
    plan: PipelinePlan,
    out: Path,
    edge: PipelineEdge,
    fanout: FanoutConfig | None = None,
    device: str = "cpu",
) -> list[Step]:
    """Every step of the experiment, in order; ``fanout`` (``--workers``, ``--ray-address``)
    spreads simulate's runs; training, evaluation and driving on ``device`` (``--device``: cpu,
    cuda or cuda:N; shown in the commands where it is not cpu).

    After simulate comes one stretch of independent steps (``run_pipeline`` sends it to the
    workers): the trainings (each at ``TRAIN_THREADS``), the dataset summary (its printed text
    shown by ``edge.show``), the evaluations (the learned ones wait for their run:
    ``Step.needs``), the drives course by course (the learned ones wait for the nav run; the
    controls need none, and fill the workers meanwhile); then the tables and the report. On a
    GPU (``device`` not cpu) training and evaluation stay in this process, one after the other
    (a worker is given no GPU)."""
    from riskmap.costmaps.networks import CostmapNetConfig
    from riskmap.experiments.evaluation import EvaluateRequest, evaluate_method
    from riskmap.experiments.generate import SimulationConfig, simulate_split
    from riskmap.experiments.tables import write_nav_table, write_tables
    from riskmap.irl.run import train_run
    from riskmap.irl.trainer import TrainConfig
    from riskmap.mppi import MPPIConfig

    at = ExperimentLayout(out)
    data = plan.data_preset
    fan = fanout or FanoutConfig()
    flags = fanout_flags(fan)
    stats_flags = ("--cost_per_metre", "true") if plan.cost_per_metre else ()
    sim = SimulationConfig.from_preset(data)
    sim = replace(sim, expert=replace(sim.expert, sighted=plan.sighted_expert))
    flags_sim = ("--preset", data, *(("--expert.sighted", "true") if plan.sighted_expert else ()))

    def simulate(split_out: Path, split: str, seed: int, driving_s: float | None) -> Step:
        argv = ["simulate", "--out", str(split_out), *flags_sim]
        argv += ["--split", split] if split != "train" else []
        argv += ["--seed", str(seed)] if seed != 0 else []
        argv += ["--driving-s", f"{driving_s:g}"] if driving_s is not None else []
        return Step(
            (*argv, *flags),
            lambda: simulate_split(split_out, data, split, seed, driving_s, config=sim, fanout=fan),
        )

    steps = [
        simulate(at.train, "train", 0, None),
        simulate(at.test, "test", 0, None),
        simulate(at.val, "test", VAL_SEED, plan.val_driving_s),
    ]
    on = [] if device == "cpu" else ["--device", device]
    apart = device == "cpu"  # training and evaluation may go to the workers
    # a worker has no terminal to draw progress on (and the CLI's edge is not sent there)
    progress = None if fan.uses_ray and apart else edge.train_progress

    def train(model: str, seed: int, epochs: int, algo: str, run: Path) -> Step:
        how = plan.training[model]
        argv = ["train", "--data", str(at.train), "--model", model]
        argv += ["--algo", "vi"] if algo == "vi" else ["--seed", str(seed)]
        argv += ["--epochs", str(epochs), "--ensemble", str(how.ensemble)]
        per_epoch = plan.vi_samples if algo == "vi" else None
        argv += [] if per_epoch is None else ["--samples_per_epoch", str(per_epoch)]
        default_lr = how.learning_rate == TrainConfig.learning_rate
        argv += [] if default_lr else ["--lr", f"{how.learning_rate:g}"]
        argv += ["--val-data", str(at.val), "--resume", "--out", str(run)]
        argv += ["--threads", str(TRAIN_THREADS), *on]
        config = TrainConfig(
            model=CostmapNetConfig(kind=model, members=how.ensemble),  # type: ignore[arg-type]
            epochs=epochs,
            learning_rate=how.learning_rate,
            seed=seed,
            algo=algo,  # type: ignore[arg-type]
            samples_per_epoch=per_epoch,
        )
        return Step(
            tuple(argv),
            lambda: train_run(
                config,
                at.train,
                run,
                resume=True,
                val_data=at.val,
                progress=progress,
                device=device,
                threads=TRAIN_THREADS,
            ),
            independent=apart,
            makes=run,
        )

    learned = [(m, s, at.run(m, s).root) for m in plan.models for s in plan.train_seeds]
    vi_run = at.vi_run(plan.vi_model).root
    stretch = [train(m, s, plan.training[m].epochs, "mppi", run) for m, s, run in learned]
    stretch.append(train(plan.vi_model, 0, plan.vi_epochs, "vi", vi_run))
    stretch.append(  # it reads the training split only; its summary comes back as text
        Step(
            ("dataset", "stats", str(at.train), *stats_flags),
            lambda: printed(edge.dataset_stats, at.train, plan.cost_per_metre),
            independent=True,
            shows=True,
        )
    )
    solve = MPPIConfig.irl().with_(cost_per_metre=plan.cost_per_metre)
    per_metre = ("--mppi.cost_per_metre", "true") if plan.cost_per_metre else ()
    # one worker each (they run beside the other steps); on a GPU, in this process with --workers
    eval_fan = FanoutConfig() if apart else fan

    def evaluate(argv: list[str], request: EvaluateRequest, needs: tuple[Path, ...]) -> Step:
        spread = replace(
            request,
            mppi=solve,
            workers=eval_fan.workers,
            ray_address=eval_fan.ray_address,
            device=device,
        )
        shown = (*argv, *per_metre, *fanout_flags(eval_fan), *on)
        return Step(shown, lambda: evaluate_method(spread), independent=apart, needs=needs)

    for method in BASELINES:
        fit = ["--train", str(at.train)] if method in ("occupancy", "supervised") else []
        argv = ["evaluate", "--method", method, "--data", str(at.test), *fit]
        request = EvaluateRequest(
            data=at.test,
            method=method,
            out=at.baselines,
            train=at.train if fit else None,
        )
        stretch.append(evaluate([*argv, "--out", str(at.baselines)], request, ()))
    for _, _, run in learned:
        argv = ["evaluate", "--run", str(run), "--data", str(at.test)]
        stretch.append(evaluate(argv, EvaluateRequest(data=at.test, run=run), (run,)))
    nav_run = at.run(plan.nav_model, 0).root
    steps += stretch + navigation_steps(
        at, nav_run, plan.course_seeds, plan.nav_nus, plan.nav_preset, device
    )
    table_inputs = [*(run for _, _, run in learned), vi_run, at.baselines]
    steps.append(
        Step(
            ("table", "--runs", *(str(p) for p in table_inputs), "--out", str(at.tables)),
            lambda: write_tables(table_inputs, 0.0, at.tables),
        )
    )
    steps.append(
        Step(
            ("nav-table", str(at.navigation), "--out", str(at.tables)),
            lambda: write_nav_table([at.navigation], at.tables),
        )
    )
    steps.append(Step(("report", str(out)), lambda: edge.report(out)))
    return steps


class _Quiet:
    """A ``PipelineEdge`` for listing steps (nothing above the pipeline is called)."""

    train_progress = None

    def announce(self, step: Step, kept: bool) -> None:
        pass

    def dataset_stats(self, split: Path, cost_per_metre: bool = False) -> None:
        pass

    def report(self, root: Path) -> Path:
        return ExperimentLayout(root).report_page

    def show(self, text: str) -> None:
        pass


def pipeline_steps(
    plan: PipelinePlan, out: Path, fanout: FanoutConfig | None = None
) -> list[list[str]]:
    """Every step's `riskmap` command, in order (argv lists without ``riskmap``)."""
    return [list(step.argv) for step in plan_steps(plan, out, _Quiet(), fanout)]


def fanout_flags(fanout: FanoutConfig) -> tuple[str, ...]:
    """The ``--workers`` / ``--ray-address`` flags of ``fanout`` (none for the default)."""
    flags = ("--workers", str(fanout.workers)) if fanout.workers != 1 else ()
    address = ("--ray-address", fanout.ray_address) if fanout.ray_address is not None else ()
    return (*flags, *address)


def navigation_result_path(step: list[str]) -> Path | None:
    """The JSON a ``navigate`` step writes (None for any other step)."""
    from riskmap.eval.navigation import result_filename

    if step[0] != "navigate":
        return None

    def value(flag: str, default: str) -> str:
        return step[step.index(flag) + 1] if flag in step else default

    method, nu = value("--method", "learned"), float(value("--nu", "0"))
    return Path(value("--out", "")) / result_filename(method, nu, int(value("--course-seed", "1")))


def run_pipeline(
    plan: PipelinePlan,
    out: Path,
    edge: PipelineEdge,
    fanout: FanoutConfig | None = None,
    device: str = "cpu",
) -> Path:
    """Run ``plan_steps`` by ``riskmap.experiments.steps.run_steps`` (a failing step raises:
    ValueError names what to change); returns the report's path. ``fanout``: one Ray runtime
    for the whole pipeline (started before any step, so a refused address writes nothing);
    simulate spreads its runs over it, and the stretch of independent steps (trainings,
    evaluations, drives) goes to the workers at once, announced and finished in order.
    ``device`` is checked before any step."""
    from riskmap.device import resolve_device

    resolve_device(device)
    fan = fanout or FanoutConfig()
    with Fanout(fan) as pool:
        run_steps(plan_steps(plan, out, edge, fan, device), pool, edge)
    return ExperimentLayout(out).report_page


__all__ = [
    "PLANS",
    "TRAIN_THREADS",
    "VI_SAMPLES",
    "PipelineEdge",
    "PipelinePlan",
    "Step",
    "navigation_result_path",
    "pipeline_steps",
    "plan_steps",
    "run_name",
    "run_pipeline",
]
