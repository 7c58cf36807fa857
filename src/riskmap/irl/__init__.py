"""Fast MaxEnt IRL: state visitation from MPPI samples, the costmap gradient, the trainer, and
``train_run`` (a training run in a run folder, as ``riskmap train`` does it)."""

from riskmap.costmaps.run_folder import RunFolder
from riskmap.irl.run import TrainProgress, TrainRunConfig, TrainRunResult, train_run
from riskmap.irl.trainer import TrainConfig
from riskmap.irl.visitation import maxent_costmap_gradient, state_visitation

__all__ = [
    "RunFolder",
    "TrainConfig",
    "TrainProgress",
    "TrainRunConfig",
    "TrainRunResult",
    "maxent_costmap_gradient",
    "state_visitation",
    "train_run",
]
