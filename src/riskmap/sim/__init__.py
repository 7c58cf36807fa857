"""A procedural off-road test site and a simulated spinning lidar (riskmap's default data)."""

from riskmap.sim.config import (
    CLASS_NAMES,
    LidarConfig,
    WorldConfig,
)
from riskmap.sim.world import World

__all__ = ["CLASS_NAMES", "LidarConfig", "World", "WorldConfig"]
