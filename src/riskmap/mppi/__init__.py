"""Batched MPPI over a kinematic bicycle model: the inner RL solve of IRL and the on-board MPC."""

from riskmap.mppi.config import BicycleConfig, MPPIConfig, NoiseConfig
from riskmap.mppi.model import rollout, step
from riskmap.mppi.solver import MPPI, MPPISolution

__all__ = ["MPPI", "BicycleConfig", "MPPIConfig", "MPPISolution", "NoiseConfig", "rollout", "step"]
