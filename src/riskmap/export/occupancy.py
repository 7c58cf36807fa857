"""nav_msgs/OccupancyGrid of a cost layer, in the conventions Nav2 and map_server read.

OccupancyGrid (ROS 1 and ROS 2 alike): ``info.origin`` is the pose of the **lower-left corner**
of cell (0, 0) (its low x, low y corner, not its centre) in the header's frame; ``info.width`` is
the number of cells along x, ``info.height`` along y; ``data`` is int8, **row-major from cell
(0, 0)**, x fastest: the cell at column c (along +x) and row r (along +y) is ``data[r * width +
c]``; values are 0 (free) ... 100 (lethal), -1 unknown.

riskmap's layers are ``[ix, iy]`` on a ``GridSpec`` whose ``origin`` is the low corner of cell
(0, 0), so with an identity orientation: ``info.origin = grid.origin``, ``width = nx``,
``height = ny`` and ``data[iy * nx + ix] = value[ix, iy]``, i.e. ``data = value.T.ravel()``.
Tested in ``tests/ingest/test_occupancy.py`` against a hand-placed cell.

A cost c becomes ``round(100 * clip((c - lo) / (hi - lo), 0, 1))``; ``(lo, hi)`` is fixed by the
caller or, by default, the lowest and highest cost of the map's known cells (so each grid spans
0 ... 100; a map of one cost is all 0). Unknown cells (the feature map's ``unknown`` layer, or a
NaN cost) are -1.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from riskmap.grid import GridSpec

OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
OCCUPIED = 100
"""The OccupancyGrid value of the highest cost (lethal in Nav2's static layer)."""
UNKNOWN = -1
"""The OccupancyGrid value of an unknown cell."""


def occupancy_values(
    cost: np.ndarray, unknown: np.ndarray, cost_range: tuple[float, float] | None = None
) -> np.ndarray:
    """int8 [nx, ny] OccupancyGrid values (0 ... 100, -1 unknown) of a cost layer.

    cost: [nx, ny] costs (any units; NaN counts as unknown); unknown: bool [nx, ny], True where
    the map has no data; cost_range: (lo, hi) mapped to 0 and 100 (lo < hi, finite), or None for
    the known cells' min and max.
    """
    cost = np.asarray(cost, dtype=np.float64)
    unknown = np.asarray(unknown, dtype=bool) | ~np.isfinite(cost)
    if unknown.shape != cost.shape:
        raise ValueError(
            f"unknown must have the cost's shape {list(cost.shape)}, got {list(unknown.shape)}"
        )
    if cost_range is None:
        known = cost[~unknown]
        lo, hi = (float(known.min()), float(known.max())) if known.size else (0.0, 1.0)
    else:
        lo, hi = (float(v) for v in cost_range)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ValueError(f"cost_range must be finite (lo, hi) with lo < hi, got {cost_range}")
    span = hi - lo
    scaled = np.zeros_like(cost) if span <= 0 else (np.where(unknown, lo, cost) - lo) / span
    values = np.rint(OCCUPIED * np.clip(scaled, 0.0, 1.0)).astype(np.int8)
    values[unknown] = UNKNOWN
    return values


def occupancy_message(
    typestore: Any, ros1: bool, grid: GridSpec, values: np.ndarray, stamp_ns: int, frame: str
) -> Any:
    """A nav_msgs/OccupancyGrid of int8 values [nx, ny] on ``grid`` (see the module doc), origin
    at the grid's low corner with identity orientation, z 0, stamped ``stamp_ns`` [ns]."""
    grid.check_array(values, "values")
    T = typestore.types
    nx, ny = grid.shape
    stamp = T["builtin_interfaces/msg/Time"](
        sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000)
    )
    header = (
        T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame)
        if ros1
        else T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)
    )
    origin = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](float(grid.origin[0]), float(grid.origin[1]), 0.0),
        orientation=T["geometry_msgs/msg/Quaternion"](0.0, 0.0, 0.0, 1.0),
    )
    info = T["nav_msgs/msg/MapMetaData"](
        map_load_time=stamp, resolution=float(grid.resolution), width=nx, height=ny, origin=origin
    )
    data = np.ascontiguousarray(np.asarray(values, dtype=np.int8).T).ravel()  # [ny * nx], x fastest
    return T[OCCUPANCY_GRID](header=header, info=info, data=data)


def read_occupancy(msg: Any) -> tuple[GridSpec, np.ndarray]:
    """A deserialized OccupancyGrid (identity orientation) -> (grid, int8 values [nx, ny])."""
    info = msg.info
    q = info.origin.orientation
    if abs(q.x) + abs(q.y) + abs(q.z) > 1e-9:
        raise ValueError("OccupancyGrid origin is rotated; riskmap reads axis-aligned grids only")
    nx, ny = int(info.width), int(info.height)
    grid = GridSpec(
        origin=(float(info.origin.position.x), float(info.origin.position.y)),
        resolution=float(info.resolution),
        shape=(nx, ny),
    )
    data = np.asarray(msg.data, dtype=np.int8)
    if data.size != nx * ny:
        raise ValueError(f"OccupancyGrid has {data.size} cells; width {nx} x height {ny} expected")
    return grid, np.ascontiguousarray(data.reshape(ny, nx).T)
