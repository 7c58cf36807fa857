"""riskmap: risk-aware off-road costmaps learned from expert driving.

Fast MaxEnt inverse RL with a batched MPPI planner as the inner solve, ensembles of small
fully-convolutional costmap networks fused per cell with CVaR (Triest et al., ICRA 2023).
"""

from riskmap.grid import GridSpec

__version__ = "0.1.0"
__all__ = ["GridSpec", "__version__"]
