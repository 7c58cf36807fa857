"""Fast MaxEnt IRL: state visitation from MPPI samples and the costmap gradient."""

from riskmap.irl.visitation import maxent_costmap_gradient, state_visitation

__all__ = ["maxent_costmap_gradient", "state_visitation"]
