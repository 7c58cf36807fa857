"""PointCloud2 decoding for any field layout, checked against the packed values."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from riskmap.ingest.pointcloud import CloudLayout, decode_pointcloud2, pack_points


def message(packed: dict, **changes: object) -> SimpleNamespace:
    fields = [
        SimpleNamespace(name=n, offset=o, datatype=d, count=c) for n, o, d, c in packed["fields"]
    ]
    return SimpleNamespace(**({**packed, "fields": fields} | changes))


POINTS = np.random.default_rng(0).uniform(-40, 40, size=(50, 3))


@pytest.mark.parametrize(
    "layout",
    [
        CloudLayout("f8"),
        CloudLayout("f4"),
        CloudLayout("f4", intensity=False),
        CloudLayout("f4", ring=True, pad_bytes=10),
        CloudLayout("f8", big_endian=True, pad_bytes=3),
    ],
)
def test_decode_any_layout(layout: CloudLayout) -> None:
    intensity = np.linspace(0, 1, len(POINTS), dtype=np.float32)
    cloud = decode_pointcloud2(message(pack_points(POINTS, intensity, layout)))
    expected = POINTS.astype(np.float32).astype(np.float64) if layout.xyz_type == "f4" else POINTS
    np.testing.assert_array_equal(cloud.points, expected)
    assert cloud.dropped == 0
    if layout.intensity:
        np.testing.assert_array_equal(cloud.intensity, intensity)
    else:
        assert cloud.intensity is None


def test_nan_points_dropped_and_counted() -> None:
    pts = POINTS.copy()
    pts[[3, 7], 1] = np.nan
    pts[9, 2] = np.inf
    cloud = decode_pointcloud2(message(pack_points(pts), is_dense=False))
    assert cloud.dropped == 3
    np.testing.assert_array_equal(
        cloud.points, np.delete(pts, [3, 7, 9], axis=0).astype(np.float32)
    )


def test_organized_cloud_with_row_padding() -> None:
    packed = pack_points(POINTS[:48])
    step = packed["point_step"]
    rows = packed["data"].reshape(4, 12 * step)
    padded = np.concatenate([rows, np.zeros((4, 5), np.uint8)], axis=1).ravel()
    msg = message(packed, height=4, width=12, row_step=12 * step + 5, data=padded)
    np.testing.assert_array_equal(decode_pointcloud2(msg).points, POINTS[:48].astype(np.float32))


def test_integer_xyz() -> None:
    msg = message(
        {
            "fields": [("x", 0, 3, 1), ("y", 2, 3, 1), ("z", 4, 3, 1)],
            "point_step": 6, "row_step": 12, "width": 2, "height": 1, "is_bigendian": False,
            "data": np.array([[1, -2, 3], [4, 5, -6]], "<i2").view(np.uint8).ravel(),
        }
    )  # fmt: skip
    np.testing.assert_array_equal(decode_pointcloud2(msg).points, [[1, -2, 3], [4, 5, -6]])


def test_missing_field_and_short_data() -> None:
    packed = pack_points(POINTS)
    no_z = message(packed, fields=[f for f in message(packed).fields if f.name != "z"])
    with pytest.raises(ValueError, match=r"no z field; its fields are \['x', 'y', 'intensity'\]"):
        decode_pointcloud2(no_z, "/points")
    with pytest.raises(ValueError, match="holds 100 bytes"):
        decode_pointcloud2(message(packed, data=packed["data"][:100]))


def test_organized_cloud_packs_rows_and_keeps_nan_slots() -> None:
    """pack_points(height=4): 4 rows of 12, row r column c at r * 12 + c; NaN points (missing
    returns) are packed and dropped by the decoder, in row-major order."""
    pts = POINTS[:48].copy()
    pts[[5, 30], 0] = np.nan
    packed = pack_points(pts, layout=CloudLayout("f8"), height=4)
    assert (packed["height"], packed["width"]) == (4, 12)
    assert packed["row_step"] == 12 * packed["point_step"]
    cloud = decode_pointcloud2(message(packed))
    assert cloud.dropped == 2
    np.testing.assert_array_equal(cloud.points, np.delete(pts, [5, 30], axis=0))
    with pytest.raises(ValueError, match="do not fill 5 rows"):
        pack_points(pts, height=5)


def test_rotate_translate_is_the_plain_expression_bit_for_bit() -> None:
    from riskmap.ingest.frames import quat_from_rpy, quat_to_matrix, rotate_translate

    pts = np.random.default_rng(1).uniform(-60, 60, size=(5000, 3))
    r = quat_to_matrix(np.array(quat_from_rpy(0.02, -0.03, 2.1)))
    t = np.array([5.1e5, 4.2e6, 12.25])
    np.testing.assert_array_equal(rotate_translate(pts, r, t), pts @ r.T + t)
