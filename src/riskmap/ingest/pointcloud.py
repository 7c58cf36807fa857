"""sensor_msgs/PointCloud2 <-> NumPy, for any field layout; no ROS and no rosbags needed.

A cloud is ``height x width`` points of ``point_step`` bytes each, rows ``row_step`` bytes apart
(row padding allowed). Each field has a name, a byte ``offset`` within the point, a ``datatype``
(``DATATYPES``) and a ``count``. Decoding builds one structured dtype from them (so padding,
unused fields and any mix of types cost nothing) and reads x, y, z (and intensity, if present).
Points with a non-finite coordinate are dropped (non-dense clouds mark missing returns with NaN).

The message is duck-typed: anything with ``fields`` (each with ``name``, ``offset``,
``datatype``, ``count``), ``height``, ``width``, ``point_step``, ``row_step``, ``is_bigendian``
and ``data`` (bytes or uint8 array), as rosbags deserializes it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

DATATYPES: dict[int, str] = {
    1: "i1",  # INT8
    2: "u1",  # UINT8
    3: "i2",  # INT16
    4: "u2",  # UINT16
    5: "i4",  # INT32
    6: "u4",  # UINT32
    7: "f4",  # FLOAT32
    8: "f8",  # FLOAT64
}
"""sensor_msgs/PointField datatype code -> NumPy type code (byte order added per cloud)."""
DATATYPE_CODES: dict[str, int] = {v: k for k, v in DATATYPES.items()}
XYZ = ("x", "y", "z")
INTENSITY = "intensity"


@dataclass(frozen=True, eq=False)
class DecodedCloud:
    """The finite points of one cloud, in the cloud's own frame."""

    points: np.ndarray
    """float64 [N, 3] x, y, z [m]."""
    intensity: np.ndarray | None
    """float32 [N] intensity (the sensor's units), or None when the cloud has no such field."""
    dropped: int
    """Points dropped for a non-finite coordinate."""


def cloud_dtype(msg: Any, names: tuple[str, ...]) -> np.dtype:
    """The structured dtype reading ``names`` from ``msg``'s points (itemsize = point_step)."""
    order = ">" if bool(msg.is_bigendian) else "<"
    fields = {f.name: f for f in msg.fields}
    formats, offsets = [], []
    for name in names:
        f = fields[name]
        if int(f.datatype) not in DATATYPES:
            raise ValueError(
                f"PointCloud2 field {name!r} has datatype {f.datatype}; expected one of "
                f"{sorted(DATATYPES)} (sensor_msgs/PointField INT8 ... FLOAT64)"
            )
        formats.append(order + DATATYPES[int(f.datatype)])
        offsets.append(int(f.offset))
        if int(f.offset) + np.dtype(formats[-1]).itemsize > int(msg.point_step):
            raise ValueError(
                f"PointCloud2 field {name!r} at offset {f.offset} runs past point_step "
                f"{msg.point_step} bytes"
            )
    return np.dtype(
        {"names": list(names), "formats": formats, "offsets": offsets, "itemsize": msg.point_step}
    )


def decode_pointcloud2(msg: Any, topic: str = "the cloud") -> DecodedCloud:
    """The finite xyz [m] (and intensity) of a PointCloud2 message, in its frame.

    ValueError when x, y or z is missing (naming the fields the cloud has) or when ``data`` is
    shorter than height * row_step.
    """
    names = [f.name for f in msg.fields]
    missing = [n for n in XYZ if n not in names]
    if missing:
        raise ValueError(
            f"PointCloud2 on {topic} has no {', '.join(missing)} field; its fields are "
            f"{names}. riskmap needs x, y and z"
        )
    wanted = (*XYZ, INTENSITY) if INTENSITY in names else XYZ
    dtype = cloud_dtype(msg, wanted)
    height, width = int(msg.height), int(msg.width)
    point_step, row_step = int(msg.point_step), int(msg.row_step)
    raw = np.frombuffer(memoryview(msg.data), dtype=np.uint8)
    if row_step < width * point_step or raw.size < height * row_step:
        raise ValueError(
            f"PointCloud2 on {topic} holds {raw.size} bytes; height {height} x row_step "
            f"{row_step} (>= width {width} x point_step {point_step}) needs {height * row_step}"
        )
    if row_step == width * point_step:
        body = raw[: height * row_step]
    else:  # rows padded: drop each row's tail
        body = raw[: height * row_step].reshape(height, row_step)[:, : width * point_step]
    pts = np.frombuffer(np.ascontiguousarray(body).data, dtype=dtype)  # [N] records
    columns = [pts[name] for name in XYZ]  # [N] each, in the field's own type
    # A point is dropped where a coordinate is NaN or inf (a float32 one stays so in float64).
    # Built and applied per column (1-D), not on an [N, 3] array: the same points, ~3x faster.
    finite = np.isfinite(columns[0]) & np.isfinite(columns[1]) & np.isfinite(columns[2])
    dropped = int(pts.size - np.count_nonzero(finite))
    keep = finite if dropped else slice(None)
    xyz = np.empty((pts.size - dropped, 3), dtype=np.float64)
    for k, column in enumerate(columns):
        xyz[:, k] = column[keep]
    intensity = pts[INTENSITY][keep].astype(np.float32) if INTENSITY in wanted else None
    return DecodedCloud(points=xyz, intensity=intensity, dropped=dropped)


@dataclass(frozen=True)
class CloudLayout:
    """How to pack points into a PointCloud2 (for writing test bags and exports)."""

    xyz_type: str = "f4"
    """NumPy code of x, y, z: ``"f4"`` or ``"f8"``."""
    intensity: bool = True
    """Write an intensity field (float32)."""
    ring: bool = False
    """Write a uint16 ring field (as Velodyne drivers do)."""
    pad_bytes: int = 0
    """Extra bytes at the end of every point (point_step padding)."""
    big_endian: bool = False
    """Byte order of the data."""


def pack_points(
    points: np.ndarray,
    intensity: np.ndarray | None = None,
    layout: CloudLayout | None = None,
    height: int = 1,
) -> dict[str, Any]:
    """Bytes and field table of a cloud of points [N, 3] in ``height`` rows of N / height.

    height 1: a single-row cloud (as most lidar drivers publish); height > 1: an organized one
    (row r, column c is point r * width + c; rows are beams, a NaN point a missing return).
    Returns ``fields`` (list of (name, offset, datatype code, count)), ``point_step``,
    ``row_step``, ``width``, ``height``, ``is_bigendian`` and ``data`` (uint8 array).
    """
    layout = layout or CloudLayout()
    if isinstance(height, bool) or int(height) != height or height < 1:
        raise ValueError(f"height must be an integer >= 1, got {height!r}")
    if len(points) % int(height):
        raise ValueError(f"{len(points)} points do not fill {height} rows of equal width")
    if layout.xyz_type not in ("f4", "f8"):
        raise ValueError(f"xyz_type must be 'f4' or 'f8', got {layout.xyz_type!r}")
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must be [N, 3], got {list(points.shape)}")
    order = ">" if layout.big_endian else "<"
    names, formats, offsets = [], [], []
    offset = 0
    for name, code in (
        [(n, layout.xyz_type) for n in XYZ]
        + ([(INTENSITY, "f4")] if layout.intensity else [])
        + ([("ring", "u2")] if layout.ring else [])
    ):
        names.append(name)
        formats.append(order + code)
        offsets.append(offset)
        offset += np.dtype(code).itemsize
    point_step = offset + int(layout.pad_bytes)
    dtype = np.dtype(
        {"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step}
    )
    records = np.zeros(len(points), dtype=dtype)
    for k, name in enumerate(XYZ):
        records[name] = points[:, k]
    if layout.intensity:
        records[INTENSITY] = 0.0 if intensity is None else intensity
    fields = [
        (name, off, DATATYPE_CODES[f[1:]], 1)
        for name, f, off in zip(names, formats, offsets, strict=True)
    ]
    width = len(points) // int(height)
    return {
        "fields": fields,
        "point_step": point_step,
        "row_step": point_step * width,
        "width": width,
        "height": int(height),
        "is_bigendian": layout.big_endian,
        "data": np.frombuffer(records.tobytes(), dtype=np.uint8),
    }
