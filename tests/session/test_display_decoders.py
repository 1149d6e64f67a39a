"""PointCloud2, LaserScan and OccupancyGrid decoding against independent references: clouds of every field layout
built byte by byte and read back point by point with ``struct``; scans and maps serialised and deserialised by
rosbags. Malformed bytes of every display type give MalformedMessageError, never another exception."""

from __future__ import annotations

import contextlib
import dataclasses
import math
import struct

import numpy as np
import pytest
from support.display_messages import (
    STORE,
    cdr,
    laser_scan,
    occupancy_grid,
    point_cloud2,
    reference_matrices,
    sample_messages,
)

from apollo_blender_core.errors import SessionError
from apollo_blender_core.session.decode.cdr_cursor import MalformedMessageError
from apollo_blender_core.session.decode.display_decoders import DISPLAY_DECODERS, decode_display
from apollo_blender_core.session.decode.laserscan import LASER_SCAN_TYPE, decode_laser_scan
from apollo_blender_core.session.decode.occupancy import OCCUPANCY_GRID_TYPE, decode_occupancy_grid
from apollo_blender_core.session.decode.pointcloud import POINT_CLOUD2_TYPE, decode_point_cloud2

INT8, UINT8, INT16, UINT16, INT32, UINT32, FLOAT32, FLOAT64 = range(1, 9)
FMT = {INT8: "b", UINT8: "B", INT16: "h", UINT16: "H", INT32: "i", UINT32: "I", FLOAT32: "f", FLOAT64: "d"}
Fields = list[tuple[str, int, int, int]]


def pack_cloud(rng: np.random.Generator, fields: Fields, height: int, width: int, point_step: int, row_step: int,
               *, big_endian: bool = False, holes: float = 0.0) -> bytes:
    """Point data written field by field with struct; padding bytes hold 0xAB. Packed colours are written as raw
    uint32 bit patterns (for FLOAT32 fields too: PCL's alpha 0xFF makes them NaN patterns); ``holes``: the share
    of points given a NaN or infinite coordinate."""
    order = ">" if big_endian else "<"
    buf = bytearray(b"\xab" * max(height * row_step, height * width * point_step))
    for r in range(height):
        for c in range(width):
            base = r * row_step + c * point_step
            for name, offset, datatype, count in fields:
                for k in range(max(count, 1)):
                    at = base + offset + k * struct.calcsize(FMT[datatype])
                    if name in ("rgb", "rgba"):
                        struct.pack_into(order + "I", buf, at, int(rng.integers(0, 2**32)))
                    elif datatype in (FLOAT32, FLOAT64):
                        value = float(rng.uniform(-20, 20))
                        if name in "xyz" and rng.random() < holes:
                            value = float(rng.choice([np.nan, np.inf, -np.inf]))
                        struct.pack_into(order + FMT[datatype], buf, at, value)
                    else:
                        info = np.iinfo(np.dtype(FMT[datatype]))
                        struct.pack_into(order + FMT[datatype], buf, at, int(rng.integers(info.min, info.max)))
    return bytes(buf)


def reference_cloud(fields: Fields, data: bytes, height: int, width: int, point_step: int, row_step: int,
                    big_endian: bool) -> dict[str, np.ndarray | None]:
    """RViz's reading of a cloud, one point at a time."""
    order = ">" if big_endian else "<"
    first = {name: (offset, datatype) for name, offset, datatype, _ in reversed(fields)}
    colour = "rgba" if "rgba" in first else "rgb" if "rgb" in first else None
    points, rgb, alpha, intensity = [], [], [], []
    for r in range(height):
        for c in range(width):
            base = r * row_step + c * point_step

            def read(name: str, fmt: str | None = None, base: int = base) -> float:
                offset, datatype = first[name]
                return struct.unpack_from(order + (fmt or FMT[datatype]), data, base + offset)[0]

            xyz = [float(read(a)) for a in "xyz"]
            if not all(math.isfinite(v) for v in xyz):
                continue
            points.append(xyz)
            if colour:
                bits = int(read(colour, "I"))
                rgb.append([((bits >> 16) & 255) / 255, ((bits >> 8) & 255) / 255, (bits & 255) / 255])
                alpha.append((bits >> 24) / 255)
            if "intensity" in first:
                intensity.append(read("intensity"))
    return {
        "points": np.array(points, np.float64).reshape(-1, 3),
        "rgb": np.array(rgb, np.float32).reshape(-1, 3) if colour else None,
        "alpha": np.array(alpha, np.float32) if colour == "rgba" else None,
        "intensity": np.array(intensity, np.float32) if "intensity" in first else None,
    }


XYZ_F32: Fields = [("x", 0, FLOAT32, 1), ("y", 4, FLOAT32, 1), ("z", 8, FLOAT32, 1)]
LAYOUTS = {  # name: (fields, height, width, point_step, row_step padding, big-endian points, share of holes)
    "xyz float32, tight": (XYZ_F32, 1, 50, 12, 0, False, 0.0),
    "PCL xyz + rgb as float32, padded": ([*XYZ_F32, ("rgb", 16, FLOAT32, 1)], 1, 40, 32, 0, False, 0.0),
    "xyz float64 + intensity + ring": ([("x", 0, FLOAT64, 1), ("y", 8, FLOAT64, 1), ("z", 16, FLOAT64, 1),
                                        ("intensity", 24, FLOAT32, 1), ("ring", 28, UINT16, 1)], 1, 30, 32, 0,
                                       False, 0.0),
    "big-endian rgba uint32 + uint16 intensity": ([*XYZ_F32, ("rgba", 12, UINT32, 1), ("intensity", 16, UINT16, 1)],
                                                  1, 25, 18, 0, True, 0.0),
    "organised with NaNs, row padding": ([*XYZ_F32, ("rgb", 12, UINT32, 1)], 4, 6, 16, 8, False, 0.3),
    "organised float64 big-endian with holes": ([("z", 0, FLOAT64, 1), ("x", 8, FLOAT64, 1), ("y", 16, FLOAT64, 1),
                                                 ("rgb", 28, INT32, 1)], 3, 5, 40, 3, True, 0.4),
    "int16 xyz + float64 intensity + normal x3": ([("x", 0, INT16, 1), ("y", 2, INT16, 1), ("z", 4, INT16, 1),
                                                   ("intensity", 8, FLOAT64, 1), ("normal", 16, FLOAT32, 3)],
                                                  1, 20, 28, 0, False, 0.0),
    "duplicate field name (first counts)": ([*XYZ_F32, ("intensity", 12, UINT8, 1), ("intensity", 13, INT8, 1)],
                                            1, 10, 14, 0, False, 0.0),
    "empty": (XYZ_F32, 1, 0, 12, 0, False, 0.0),
}


@pytest.mark.parametrize("little", [True, False], ids=["CDR LE", "CDR BE"])
@pytest.mark.parametrize("name", list(LAYOUTS))
def test_point_cloud2_matches_point_by_point_reference(name: str, little: bool) -> None:
    fields, height, width, point_step, padding, big, holes = LAYOUTS[name]
    row_step = width * point_step + padding
    rng = np.random.default_rng(len(name))
    data = pack_cloud(rng, fields, height, width, point_step, row_step, big_endian=big, holes=holes)
    msg = point_cloud2(height, width, fields, point_step, row_step, data, big_endian=big, frame="/velodyne")
    cloud = decode_point_cloud2(cdr(msg, POINT_CLOUD2_TYPE, little_endian=little))
    expected = reference_cloud(fields, data, height, width, point_step, row_step, big)
    assert (cloud.frame_id, cloud.stamp_ns, cloud.height, cloud.width) == ("velodyne", 7_000_000_123, height, width)
    assert [(f.name, f.offset, f.datatype, f.count) for f in cloud.fields] == fields
    np.testing.assert_array_equal(cloud.points, expected["points"])
    assert cloud.points.dtype == np.float64 and cloud.points.shape[1] == 3
    for key in ("rgb", "alpha", "intensity"):
        got, want = getattr(cloud, key), expected[key]
        assert (got is None) == (want is None), key
        if want is not None:
            assert got is not None and got.dtype == np.float32
            np.testing.assert_array_equal(got, want, err_msg=key)
    if holes:
        assert 0 < len(cloud) < height * width


def test_point_cloud2_rviz_reads_tight_rows_when_row_step_is_wrong() -> None:
    """RViz ignores row_step when the data is exactly width * height * point_step."""
    rng = np.random.default_rng(3)
    data = pack_cloud(rng, XYZ_F32, 2, 5, 12, 60)
    cloud = decode_point_cloud2(cdr(point_cloud2(2, 5, XYZ_F32, 12, 0, data), POINT_CLOUD2_TYPE))
    np.testing.assert_array_equal(cloud.points, reference_cloud(XYZ_F32, data, 2, 5, 12, 60, False)["points"])


def cloud_bytes(fields: Fields, height: int, width: int, point_step: int, row_step: int, data_len: int) -> bytes:
    return cdr(point_cloud2(height, width, fields, point_step, row_step, bytes(data_len)), POINT_CLOUD2_TYPE)


MALFORMED_CLOUDS = [
    (cloud_bytes(XYZ_F32, 1, 4, 8, 32, 32), "field 'z' (FLOAT32 x1 at offset 8) ends at byte 12, past point_step 8"),
    (cloud_bytes(XYZ_F32, 1, 4, 12, 48, 47), "47 data bytes fit neither height 1 x row_step 48"),
    (cloud_bytes(XYZ_F32, 3, 4, 12, 48, 48), "48 data bytes fit neither height 3 x row_step 48"),
    (cloud_bytes([*XYZ_F32, ("i", 12, 9, 1)], 1, 1, 16, 16, 16), "field 'i' has datatype 9"),
    (cloud_bytes(XYZ_F32[:2], 1, 1, 12, 12, 12), "no x, y, z fields (fields: ['x', 'y'])"),
    (cloud_bytes([*XYZ_F32, ("rgb", 12, UINT8, 3)], 1, 1, 16, 16, 16), "field 'rgb' is UINT8; packed colours are 4"),
    (cloud_bytes(XYZ_F32, 1, 4, 12, 48, 48)[:-5], "truncated: a sequence of 48 items at byte 108"),
    (cloud_bytes(XYZ_F32, 1, 4, 12, 48, 48)[:30], "truncated: 8 bytes needed at byte 24, but the message ends at 30"),
    (b"\x00\x01\x00", "3 bytes cannot hold a CDR message"),
    (b"\x00\x02\x00\x00" + bytes(40), "encapsulation 0002 is not plain CDR"),
]


@pytest.mark.parametrize(("data", "problem"), MALFORMED_CLOUDS, ids=[p for _, p in MALFORMED_CLOUDS])
def test_point_cloud2_malformed_names_the_problem(data: bytes, problem: str) -> None:
    with pytest.raises(MalformedMessageError, match="malformed sensor_msgs/msg/PointCloud2: ") as caught:
        decode_point_cloud2(data)
    assert problem in str(caught.value)
    assert isinstance(caught.value, SessionError)


@pytest.mark.parametrize("with_intensities", [True, False])
def test_laser_scan_keeps_valid_rays_like_rviz(with_intensities: bool) -> None:
    ranges = [1.0, np.nan, 0.2, 8.0, 0.1999, 8.001, np.inf, -np.inf, 3.25, 0.0, *np.linspace(0.5, 7.5, 30)]
    intensities = [float(i) * 10 for i in range(len(ranges))] if with_intensities else []
    data = cdr(laser_scan(ranges, intensities), LASER_SCAN_TYPE)
    scan = decode_laser_scan(data)
    msg = STORE.deserialize_cdr(data, LASER_SCAN_TYPE)
    rows = [(i, float(r)) for i, r in enumerate(msg.ranges) if math.isfinite(r) and msg.range_min <= r <= msg.range_max]
    angles = [msg.angle_min + i * msg.angle_increment for i, _ in rows]
    expected = [[r * math.cos(a), r * math.sin(a), 0.0] for (_, r), a in zip(rows, angles, strict=True)]
    assert [i for i, _ in rows] == scan.rays.tolist() and len(rows) == len(ranges) - 6
    np.testing.assert_allclose(scan.points, expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(scan.ranges, [r for _, r in rows])
    assert (scan.frame_id, scan.stamp_ns, scan.scan_time_s) == ("laser", 3_000_000_005, pytest.approx(0.1))
    if with_intensities:
        assert scan.intensity is not None
        np.testing.assert_array_equal(scan.intensity, [msg.intensities[i] for i, _ in rows])
    else:
        assert scan.intensity is None


def test_laser_scan_intensity_count_mismatch() -> None:
    with pytest.raises(MalformedMessageError, match="3 ranges but 2 intensities"):
        decode_laser_scan(cdr(laser_scan([1.0, 2.0, 3.0], [1.0, 2.0]), LASER_SCAN_TYPE))


@pytest.mark.parametrize("little", [True, False])
def test_occupancy_grid_matches_rosbags(little: bool) -> None:
    rng = np.random.default_rng(1)
    cells = rng.choice(np.array([-1, 0, 50, 100], np.int8), size=7 * 5)
    origin = np.array([-3.0, 2.0, 0.0, 0.0, 0.0, np.sin(0.4), np.cos(0.4)])
    data = cdr(occupancy_grid(7, 5, cells, origin), OCCUPANCY_GRID_TYPE, little_endian=little)
    grid = decode_occupancy_grid(data)
    msg = STORE.deserialize_cdr(data, OCCUPANCY_GRID_TYPE)
    assert (grid.width, grid.height, grid.frame_id, grid.map_load_time_ns) == (7, 5, "map", 1_000_000_002)
    assert grid.resolution == pytest.approx(0.05) and grid.data.dtype == np.int8
    np.testing.assert_array_equal(grid.data, np.asarray(msg.data).reshape(5, 7))
    assert grid.data[1, 0] == msg.data[7]  # row-major: row 1 starts after one row of width cells
    np.testing.assert_allclose(grid.T_frame_origin, reference_matrices(origin), atol=1e-15)


def test_occupancy_grid_cell_count_mismatch() -> None:
    data = cdr(occupancy_grid(4, 3, np.zeros(11), np.array([0, 0, 0, 0, 0, 0, 1.0])), OCCUPANCY_GRID_TYPE)
    with pytest.raises(MalformedMessageError, match=r"11 cells for a 4 x 3 map \(expected width \* height = 12\)"):
        decode_occupancy_grid(data)


SAMPLES = sample_messages()


def test_every_display_type_has_a_sample_and_decodes_it() -> None:
    assert sorted(SAMPLES) == sorted(DISPLAY_DECODERS)
    for msgtype, data in SAMPLES.items():
        assert decode_display(msgtype, data) is not None
    with pytest.raises(MalformedMessageError, match="no display decoder for 'std_msgs/msg/String'"):
        decode_display("std_msgs/msg/String", SAMPLES[LASER_SCAN_TYPE])


def same_decoding(a: object, b: object) -> bool:
    """Whether two decoded messages hold the same values (arrays compared elementwise, NaN equal to NaN)."""
    if dataclasses.is_dataclass(a):
        return type(a) is type(b) and all(same_decoding(getattr(a, f.name), getattr(b, f.name))
                                          for f in dataclasses.fields(a))
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    if isinstance(a, tuple):
        return isinstance(b, tuple) and len(a) == len(b) and all(map(same_decoding, a, b))
    return a == b


@pytest.mark.parametrize("msgtype", sorted(SAMPLES))
def test_truncated_and_corrupted_bytes_raise_only_malformed_message(msgtype: str) -> None:
    """A prefix of a valid message raises MalformedMessageError or, when it lacks only fields the decoder does not
    read, decodes to the same values; the message with random bytes overwritten decodes or raises
    MalformedMessageError (never IndexError, struct.error, numpy's errors, MemoryError)."""
    data = SAMPLES[msgtype]
    whole = decode_display(msgtype, data)
    for end in range(len(data)):
        try:
            part = decode_display(msgtype, data[:end])
        except MalformedMessageError:
            continue
        assert same_decoding(part, whole), end
    rng = np.random.default_rng(len(data))
    with np.errstate(invalid="ignore"):  # overwritten floats may be signalling NaNs
        for _ in range(300):
            corrupt = bytearray(data)
            for at in rng.integers(4, len(data), size=int(rng.integers(1, 4))):
                corrupt[at] = int(rng.integers(0, 256)) if rng.random() < 0.7 else 0xFF
            with contextlib.suppress(MalformedMessageError):
                decode_display(msgtype, bytes(corrupt))
