"""grid_map_msgs/GridMap <-> riskmap arrays, following ANYbotics grid_map's conventions.

grid_map (``grid_map_core``): a map has a centre ``pose`` (position of the map's centre in the
header's frame), ``length_x``, ``length_y`` [m] and ``resolution`` [m/cell]; each layer is a float32
matrix of size (rows, cols) = (length_x / res, length_y / res), NaN for unknown, stored in the
message column-major (``layout.dim[0]`` is ``"column_index"`` of size cols and stride rows * cols,
``dim[1]`` ``"row_index"`` of size rows and stride rows), with a circular buffer whose first
stored row / column are ``outer_start_index`` / ``inner_start_index``.

Index convention: unwrapped index (0, 0) is the cell at the map's **max x, max y** corner; the row
index grows toward -x and the column index toward -y. The centre of unwrapped cell (i, j) is::

    x = cx + length_x / 2 - (i + 0.5) res,   y = cy + length_y / 2 - (j + 0.5) res

riskmap's arrays are ``[ix, iy]`` with ix along +x from the low corner (``GridSpec``), cell centre
``x = ox + (ix + 0.5) res`` with ``ox = cx - length_x / 2``. So, for a map axis-aligned in its
frame (riskmap's maps are: identity orientation)::

    i = nx - 1 - ix,   j = ny - 1 - iy,   i.e.  M = A[::-1, ::-1]

and the message stores ``M`` column-major: ``data[j * rows + i] = M[i, j]``. Circular buffer:
stored (buffer) index b = (i + start) mod size, so ``M = roll(M_buffer, -start)`` on reading.
Tested in ``tests/ingest/test_gridmap.py`` against a hand-placed cell.

The ROS 1 and ROS 2 messages differ: ROS 1's GridMapInfo holds the header; ROS 2's GridMap
holds it and its GridMapInfo does not. Both are registered from their .msg text below.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from riskmap.grid import GridSpec

GRIDMAP = "grid_map_msgs/msg/GridMap"
GRIDMAP_INFO = "grid_map_msgs/msg/GridMapInfo"
COLUMN_INDEX, ROW_INDEX = "column_index", "row_index"

GRIDMAP_INFO_ROS1 = """\
std_msgs/Header header
float64 resolution
float64 length_x
float64 length_y
geometry_msgs/Pose pose
"""
GRIDMAP_INFO_ROS2 = """\
float64 resolution
float64 length_x
float64 length_y
geometry_msgs/Pose pose
"""
_GRIDMAP_BODY = """\
grid_map_msgs/GridMapInfo info
string[] layers
string[] basic_layers
std_msgs/Float32MultiArray[] data
uint16 outer_start_index
uint16 inner_start_index
"""
GRIDMAP_ROS1 = _GRIDMAP_BODY
GRIDMAP_ROS2 = "std_msgs/Header header\n" + _GRIDMAP_BODY


def register_gridmap(typestore: Any, ros1: bool) -> None:
    """Add grid_map_msgs/GridMapInfo and GridMap (ROS 1 or ROS 2 flavour) to a rosbags store."""
    from rosbags.typesys import get_types_from_msg

    if GRIDMAP in typestore.types:
        return
    types = dict(get_types_from_msg(GRIDMAP_INFO_ROS1 if ros1 else GRIDMAP_INFO_ROS2, GRIDMAP_INFO))
    types.update(get_types_from_msg(GRIDMAP_ROS1 if ros1 else GRIDMAP_ROS2, GRIDMAP))
    typestore.register(types)


def layer_to_data(layer: np.ndarray) -> np.ndarray:
    """riskmap layer [nx, ny] ([ix, iy]) -> float32 [nx * ny] grid_map column-major data
    (start indices 0)."""
    m = np.asarray(layer, dtype=np.float32)[::-1, ::-1]  # [rows = nx, cols = ny], grid_map index
    return np.ascontiguousarray(m.T).ravel()  # column-major: data[j * rows + i] = M[i, j]


def data_to_layer(
    data: np.ndarray, rows: int, cols: int, outer_start: int = 0, inner_start: int = 0,
    column_major: bool = True,
) -> np.ndarray:  # fmt: skip
    """grid_map message data -> riskmap layer float32 [nx = rows, ny = cols] ([ix, iy])."""
    flat = np.asarray(data, dtype=np.float32)
    if flat.size != rows * cols:
        raise ValueError(
            f"GridMap layer has {flat.size} values; rows {rows} x cols {cols} expected"
        )
    buffer = flat.reshape(cols, rows).T if column_major else flat.reshape(rows, cols)
    m = np.roll(buffer, (-int(outer_start), -int(inner_start)), axis=(0, 1))  # unwrapped [i, j]
    return np.ascontiguousarray(m[::-1, ::-1])


@dataclass(frozen=True, eq=False)
class GridMapData:
    """A GridMap read back into riskmap's terms."""

    grid: GridSpec
    layers: dict[str, np.ndarray]
    """name -> float32 [nx, ny] indexed [ix, iy]."""
    frame: str
    stamp_ns: int
    basic_layers: tuple[str, ...]
    center_z: float


def gridmap_message(
    typestore: Any,
    ros1: bool,
    grid: GridSpec,
    layers: dict[str, np.ndarray],
    stamp_ns: int,
    frame: str,
    basic_layers: tuple[str, ...] = (),
) -> Any:
    """A grid_map_msgs/GridMap of riskmap layers (each [nx, ny] on ``grid``), pose = map centre
    with identity orientation, z 0."""
    register_gridmap(typestore, ros1)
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
    (x0, x1, y0, y1) = grid.extent
    pose = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"]((x0 + x1) / 2, (y0 + y1) / 2, 0.0),
        orientation=T["geometry_msgs/msg/Quaternion"](0.0, 0.0, 0.0, 1.0),
    )
    sx, sy = grid.size_m
    info_args = {"resolution": grid.resolution, "length_x": sx, "length_y": sy, "pose": pose}
    info = T[GRIDMAP_INFO](header=header, **info_args) if ros1 else T[GRIDMAP_INFO](**info_args)
    dim = T["std_msgs/msg/MultiArrayDimension"]
    layout = T["std_msgs/msg/MultiArrayLayout"](
        dim=[
            dim(label=COLUMN_INDEX, size=ny, stride=nx * ny),
            dim(label=ROW_INDEX, size=nx, stride=nx),
        ],
        data_offset=0,
    )
    data = []
    for name, layer in layers.items():
        grid.check_array(layer, f"layer {name!r}")
        data.append(T["std_msgs/msg/Float32MultiArray"](layout=layout, data=layer_to_data(layer)))
    body = {
        "info": info,
        "layers": list(layers),
        "basic_layers": list(basic_layers),
        "data": data,
        "outer_start_index": 0,
        "inner_start_index": 0,
    }
    return T[GRIDMAP](**body) if ros1 else T[GRIDMAP](header=header, **body)


def read_gridmap(msg: Any) -> GridMapData:
    """A deserialized GridMap (ROS 1 or ROS 2) -> riskmap grid and layers."""
    info = msg.info
    header = info.header if hasattr(info, "header") else msg.header
    res = float(info.resolution)
    rows, cols = round(info.length_x / res), round(info.length_y / res)
    q = info.pose.orientation
    if abs(q.x) + abs(q.y) + abs(q.z) > 1e-9:
        raise ValueError("GridMap pose is rotated; riskmap reads axis-aligned maps only")
    cx, cy = info.pose.position.x, info.pose.position.y
    grid = GridSpec(
        origin=(cx - rows * res / 2, cy - cols * res / 2), resolution=res, shape=(rows, cols)
    )
    layers = {}
    for name, array in zip(msg.layers, msg.data, strict=True):
        dims = array.layout.dim
        column_major = not dims or dims[0].label == COLUMN_INDEX
        layers[name] = data_to_layer(
            np.asarray(array.data)[array.layout.data_offset :], rows, cols,
            msg.outer_start_index, msg.inner_start_index, column_major,
        )  # fmt: skip
    stamp = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
    return GridMapData(
        grid, layers, header.frame_id, stamp, tuple(msg.basic_layers), float(info.pose.position.z)
    )
