"""Property-based fuzzing of the display pipeline (hypothesis): display messages of every type with random field
values, then truncated or with bits flipped, as CDR bytes; and the checks every stage must pass.

A fuzzed message starts from a valid base message of its type (:func:`base_message`), has some of its fields
replaced (:func:`perturbed_message`: any number, boolean, string, array element, array length or list of
sub-messages, by walking the type's field definitions in the typestore), is serialised with rosbags (in either
byte order) and then maybe cut short or has some bits flipped (:func:`mutated_bytes`).

Runs are reproducible: derandomized, no example database, a bounded number of examples per test
(``APOLLO_FUZZ_EXAMPLES`` raises it for a longer campaign, see :func:`fuzz_settings`). A failure is kept as a
corpus file of CDR bytes (``tests/display_fuzz_corpus/<type>/<what it exercises>.cdr``, see :func:`corpus_cases`)
that the regression tests run through every stage.
"""

from __future__ import annotations

import dataclasses
import math
import os
import struct
import zlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st
from rosbags.typesys.store import Nodetype

from support import display_messages as dm
from support.display_messages import STORE, T

CORPUS = Path(__file__).resolve().parents[1] / "display_fuzz_corpus"
FRAMES = ("world", "sensor", "base", "/world", "nowhere", "")
"""Frame ids of fuzzed headers: ``world`` is the fixed frame, ``base`` and ``sensor`` move in it
(:mod:`support.display_scenes`), the others are unknown (drawn less often: such messages are only reported)."""
STRINGS = (*FRAMES, "rgb8", "32FC1", "mono16", "bgra8", "8UC3", "png", "jpeg", "16UC1", "bayer_rggb8", "x", "rgb",
           "intensity")
"""Strings a fuzzed string field often gets: frames, encodings, formats and field names."""
_FRAME_CHOICES = ("world", "world", "sensor", "sensor", "base", "base", "/world", "nowhere", "")
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
MULTI_ECHO = "sensor_msgs/msg/MultiEchoLaserScan"
FUZZED_TYPES = (
    "sensor_msgs/msg/PointCloud2", "sensor_msgs/msg/LaserScan", MULTI_ECHO, "nav_msgs/msg/OccupancyGrid",
    "nav_msgs/msg/Path", "geometry_msgs/msg/PolygonStamped", "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped", "geometry_msgs/msg/PoseArray", "nav_msgs/msg/Odometry",
    CAMERA_INFO, *IMAGE_TYPES, "moveit_msgs/msg/DisplayTrajectory", "trajectory_msgs/msg/JointTrajectory",
)
_INT_RANGES = {"int8": (-2**7, 2**7 - 1), "uint8": (0, 2**8 - 1), "byte": (-2**7, 2**7 - 1), "char": (0, 255),
               "int16": (-2**15, 2**15 - 1), "uint16": (0, 2**16 - 1), "int32": (-2**31, 2**31 - 1),
               "uint32": (0, 2**32 - 1), "int64": (-2**63, 2**63 - 1), "uint64": (0, 2**64 - 1)}
_NUMPY_TYPES = {"float32": np.float32, "float64": np.float64, "int8": np.int8, "uint8": np.uint8, "byte": np.int8,
                "char": np.uint8, "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
                "int64": np.int64, "uint64": np.uint64, "bool": np.bool_}


def fuzz_settings(examples: int) -> settings:
    """Settings of one fuzz test: ``examples`` examples (times ``APOLLO_FUZZ_EXAMPLES / 100`` when that is set:
    ``APOLLO_FUZZ_EXAMPLES=2000`` runs 20 times as many), derandomized, without a database or deadline."""
    scale = int(os.environ.get("APOLLO_FUZZ_EXAMPLES", "100")) / 100
    return settings(max_examples=max(1, round(examples * scale)), derandomize=True, database=None, deadline=None,
                    print_blob=False, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def fuzz_each_type(examples: int) -> Callable[[Callable[..., None]], Any]:
    """Decorate ``test(msgtype, data)``: a hypothesis test (``data``: ``st.data()``, :func:`fuzz_settings`) run for
    every fuzzed display type (one with no decoder yet is skipped)."""
    from apollo_blender_core.session.decode.display_decoders import DISPLAY_DECODERS

    types = [pytest.param(t, marks=pytest.mark.skipif(t not in DISPLAY_DECODERS, reason=f"no decoder for {t}"))
             for t in FUZZED_TYPES]

    def wrap(test: Callable[..., None]) -> Any:
        return pytest.mark.parametrize("msgtype", types)(fuzz_settings(examples)(given(data=st.data())(test)))

    return wrap


def each_corpus_case(test: Callable[..., None]) -> Any:
    """Decorate ``test(msgtype, cdr)``: run for every corpus case (:func:`corpus_cases`), named by type and case."""
    cases = [pytest.param(t, data, id=f"{t.rsplit('/', 1)[-1]}-{name}") for t, name, data in corpus_cases()]
    return pytest.mark.parametrize(("msgtype", "cdr"), cases)(test)


# ----------------------------------------------------------------------------------------------------------------
# base messages


def png_bytes(pixels: np.ndarray) -> bytes:
    """A PNG file of (h, w, 3) uint8 RGB ``pixels`` (written here, so that no imaging library is needed)."""
    height, width = pixels.shape[:2]

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    rows = b"".join(b"\x00" + pixels[i].astype(np.uint8).tobytes() for i in range(height))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b""))


def _cloud() -> Any:
    """A 2 x 3 cloud of x, y, z, rgb and intensity with finite coordinates."""
    rng = np.random.default_rng(1)
    points = np.zeros(6, np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("pad", "<f4"), ("rgb", "<u4"),
                                   ("intensity", "<f4")]))
    for axis in "xyz":
        points[axis] = rng.uniform(-2, 2, 6)
    points["rgb"] = rng.integers(0, 2**24, 6)
    points["intensity"] = rng.uniform(0, 100, 6)
    fields = [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("rgb", 16, 6, 1), ("intensity", 20, 7, 1)]
    return dm.point_cloud2(2, 3, fields, 24, 72, points.tobytes())


def _multi_echo_scan() -> Any:
    echoes = [T["sensor_msgs/msg/LaserEcho"](echoes=np.array(r, np.float32)) for r in ([1.0, 1.5], [2.0], [], [3.0])]
    return T[MULTI_ECHO](header=dm.header(3, 5, "sensor"), angle_min=-1.0, angle_max=1.0, angle_increment=0.5,
                         time_increment=1e-4, scan_time=0.1, range_min=0.2, range_max=8.0, ranges=echoes,
                         intensities=[T["sensor_msgs/msg/LaserEcho"](echoes=np.array(r, np.float32))
                                      for r in ([5.0, 6.0], [7.0], [], [8.0])])


def _camera_info() -> Any:
    K = np.array([40.0, 0.0, 3.5, 0.0, 40.0, 2.5, 0.0, 0.0, 1.0])
    P = np.array([40.0, 0.0, 3.5, 0.0, 0.0, 40.0, 2.5, 0.0, 0.0, 0.0, 1.0, 0.0])
    return T[CAMERA_INFO](header=dm.header(1, 2, "sensor"), height=6, width=8, distortion_model="plumb_bob",
                          d=np.zeros(5), k=K, r=np.eye(3).ravel(), p=P, binning_x=0, binning_y=0,
                          roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                                    do_rectify=False))


def _base_messages() -> dict[str, list[Any]]:
    rng = np.random.default_rng(0)
    samples = {msgtype: STORE.deserialize_cdr(data, msgtype) for msgtype, data in dm.sample_messages().items()}
    pixels = rng.integers(0, 256, (6, 8, 3), dtype=np.uint8)
    return {
        "sensor_msgs/msg/PointCloud2": [_cloud()],
        "sensor_msgs/msg/LaserScan": [dm.laser_scan([1.0, 2.0, np.nan, 4.0], [1.0, 2.0, 3.0, 4.0]),
                                      dm.laser_scan([1.0, 2.0, 3.0], [])],
        MULTI_ECHO: [_multi_echo_scan()],
        "nav_msgs/msg/OccupancyGrid": [samples["nav_msgs/msg/OccupancyGrid"]],
        "nav_msgs/msg/Path": [samples["nav_msgs/msg/Path"]],
        "geometry_msgs/msg/PolygonStamped": [samples["geometry_msgs/msg/PolygonStamped"]],
        "geometry_msgs/msg/PoseStamped": [samples["geometry_msgs/msg/PoseStamped"]],
        "geometry_msgs/msg/PoseWithCovarianceStamped": [samples["geometry_msgs/msg/PoseWithCovarianceStamped"]],
        "geometry_msgs/msg/PoseArray": [samples["geometry_msgs/msg/PoseArray"]],
        "nav_msgs/msg/Odometry": [samples["nav_msgs/msg/Odometry"]],
        CAMERA_INFO: [_camera_info()],
        "sensor_msgs/msg/Image": [dm.image("rgb8", 6, 8, 24, pixels.tobytes()),
                                  dm.image("32FC1", 2, 2, 8, np.array([0.5, 1.0, np.nan, 2.0], "<f4").tobytes()),
                                  dm.image("mono16", 2, 2, 4, np.arange(4, dtype="<u2").tobytes())],
        "sensor_msgs/msg/CompressedImage": [dm.compressed_image("png", png_bytes(pixels))],
        "moveit_msgs/msg/DisplayTrajectory": [samples["moveit_msgs/msg/DisplayTrajectory"]],
        "trajectory_msgs/msg/JointTrajectory": [samples["trajectory_msgs/msg/JointTrajectory"]],
    }


_BASES: dict[str, list[bytes]] | None = None


def base_message(msgtype: str, index: int = 0) -> Any:
    """A fresh copy of the ``index``-th valid base message of ``msgtype`` (a rosbags message object)."""
    global _BASES
    if _BASES is None:
        _BASES = {t: [dm.cdr(m, t) for m in ms] for t, ms in _base_messages().items()}
    options = _BASES[msgtype]
    return STORE.deserialize_cdr(options[index % len(options)], msgtype)


def base_count(msgtype: str) -> int:
    base_message(msgtype)
    assert _BASES is not None
    return len(_BASES[msgtype])


# ----------------------------------------------------------------------------------------------------------------
# random field values


def _floats(kind: str) -> st.SearchStrategy[float]:
    width = 32 if kind == "float32" else 64
    special = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1.0, -1.0, 1e-30, 1e30]
    if width == 64:
        special += [1e300, -1e300, 5e-324]
    return st.one_of(st.sampled_from(special), st.floats(width=width), st.floats(-10.0, 10.0, width=width))


def scalar_values(kind: str) -> st.SearchStrategy[Any]:
    """Values a field of the primitive type ``kind`` may hold in CDR."""
    if kind in ("float32", "float64"):
        return _floats(kind)
    if kind == "bool":
        return st.booleans()
    if kind == "string":
        return st.one_of(st.sampled_from(STRINGS), st.text(max_size=12))
    low, high = _INT_RANGES[kind]
    edges = sorted({low, high, 0, 1, min(high, 2), max(low, -1), min(high, 255), min(high, 2**31 - 1)})
    return st.one_of(st.sampled_from(edges), st.integers(low, high), st.integers(max(low, -8), min(high, 1000)))


@dataclasses.dataclass
class _Slot:
    """A place in a message a value can be put: ``set(value)``; ``kind`` the field's primitive type."""

    path: str
    kind: str
    shape: str  # "scalar", "array" (numpy of a primitive), "strings" (list of str), "messages" (list of messages)
    get: Callable[[], Any]
    set: Callable[[Any], None]


def _slots(msg: Any, msgtype: str, path: str = "") -> Iterator[_Slot]:
    """Every field of ``msg`` and its sub-messages, by the typestore's definition of ``msgtype``."""
    for name, (node, detail) in STORE.fielddefs[msgtype][1]:
        here = f"{path}.{name}" if path else name

        def getter(name: str = name) -> Any:
            return getattr(msg, name)

        def setter(value: Any, name: str = name) -> None:
            setattr(msg, name, value)

        if node == Nodetype.BASE:
            yield _Slot(here, detail[0], "scalar", getter, setter)
        elif node == Nodetype.NAME:
            yield from _slots(getattr(msg, name), detail, here)
        else:  # ARRAY or SEQUENCE of (node, detail)
            (inner, inner_detail), _ = detail
            if inner == Nodetype.BASE and inner_detail[0] == "string":
                yield _Slot(here, "string", "strings", getter, setter)
            elif inner == Nodetype.BASE:
                yield _Slot(here, inner_detail[0], "array" if node == Nodetype.SEQUENCE else "fixed", getter, setter)
            else:
                yield _Slot(here, inner_detail, "messages", getter, setter)
                for i, item in enumerate(getattr(msg, name)):
                    yield from _slots(item, inner_detail, f"{here}[{i}]")


@st.composite
def perturbed_message(draw: st.DrawFn, msgtype: str) -> Any:
    """A base message of ``msgtype`` with random frames and some fields replaced by random values."""
    msg = base_message(msgtype, draw(st.integers(0, base_count(msgtype) - 1)))
    for slot in _slots(msg, msgtype):
        if slot.path.endswith("frame_id") and draw(st.integers(0, 3)) > 0:
            slot.set(draw(st.sampled_from(_FRAME_CHOICES)))
    for _ in range(draw(st.integers(0, 4))):
        slots = list(_slots(msg, msgtype))
        slot = draw(st.sampled_from(slots))
        _perturb(draw, slot)
        note(f"{slot.path} <- {_short(slot.get())}")
    return msg


def _short(value: Any) -> str:
    text = repr(value.tolist() if isinstance(value, np.ndarray) else value)
    return text if len(text) < 200 else text[:200] + "..."


def _perturb(draw: st.DrawFn, slot: _Slot) -> None:
    if slot.shape == "scalar":
        slot.set(draw(scalar_values(slot.kind)))
        return
    if slot.shape == "strings":
        slot.set(draw(st.lists(scalar_values("string"), max_size=4)))
        return
    if slot.shape == "messages":
        items = list(slot.get())
        choice = draw(st.sampled_from(["empty", "drop", "repeat"] if items else ["empty"]))
        if choice == "empty":
            items = []
        elif choice == "drop":
            del items[draw(st.integers(0, len(items) - 1))]
        else:
            items = items + items[: draw(st.integers(1, len(items)))]
        slot.set(items)
        return
    array = np.array(slot.get(), dtype=_NUMPY_TYPES[slot.kind])
    fixed = slot.shape == "fixed"
    choice = draw(st.sampled_from(["element", "fill"] + ([] if fixed else ["resize", "float32 bytes"])))
    if choice in ("element", "fill") and array.size:
        value = draw(scalar_values(slot.kind))
        if choice == "element":
            array[draw(st.integers(0, array.size - 1))] = value
        else:
            array[:] = value
    elif choice == "resize":
        size = draw(st.integers(0, 2 * array.size + 2))
        array = np.resize(array, size) if array.size else np.zeros(size, array.dtype)
    elif choice == "float32 bytes" and array.dtype == np.uint8 and array.size >= 4:
        at = 4 * draw(st.integers(0, array.size // 4 - 1))
        array[at:at + 4] = np.frombuffer(np.float32(draw(_floats("float32"))).tobytes(), np.uint8)
    slot.set(array)


@st.composite
def mutated_bytes(draw: st.DrawFn, data: bytes) -> bytes:
    """``data``, as it is (half the time), cut short, or with 1 to 8 bits flipped after the CDR header."""
    choice = draw(st.sampled_from(["as is", "as is", "truncate", "flip"]))
    if choice == "truncate":
        cut = draw(st.integers(0, max(len(data) - 1, 0)))
        note(f"cut to {cut} of {len(data)} bytes")
        return data[:cut]
    if choice == "flip" and len(data) > 4:
        out = bytearray(data)
        for _ in range(draw(st.integers(1, 8))):
            bit = draw(st.integers(32, 8 * len(data) - 1))
            out[bit // 8] ^= 1 << (bit % 8)
        note("bits flipped")
        return bytes(out)
    return data


@st.composite
def fuzzed_cdr(draw: st.DrawFn, msgtype: str) -> bytes:
    """One fuzzed message of ``msgtype`` as CDR bytes (see the module docstring)."""
    msg = draw(perturbed_message(msgtype))
    little_endian = draw(st.integers(0, 4)) > 0  # big-endian CDR (encapsulation 00 00) a fifth of the time
    data = draw(mutated_bytes(dm.cdr(msg, msgtype, little_endian=little_endian)))
    note(f"{msgtype} CDR: {data.hex()}")
    return data


# ----------------------------------------------------------------------------------------------------------------
# checks and the corpus


def non_finite(value: Any, path: str = "", seen: set[int] | None = None) -> list[str]:
    """Paths of the non-finite floats in ``value``: numpy arrays, floats, and dataclasses, tuples, lists and dicts
    of them (other objects, such as a robot model, are not entered)."""
    seen = set() if seen is None else seen
    if id(value) in seen:
        return []
    seen.add(id(value))
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "fc" and not np.isfinite(value).all():
            return [f"{path} {value.shape}"]
        if value.dtype == object:
            return [p for i, v in enumerate(value.ravel()) for p in non_finite(v, f"{path}[{i}]", seen)]
        return []
    if isinstance(value, float | np.floating):
        return [] if math.isfinite(value) else [path]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return [p for f in dataclasses.fields(value)
                for p in non_finite(getattr(value, f.name), f"{path}.{f.name}", seen)]
    if isinstance(value, list | tuple):
        return [p for i, v in enumerate(value) for p in non_finite(v, f"{path}[{i}]", seen)]
    if isinstance(value, dict):
        return [p for k, v in value.items() for p in non_finite(v, f"{path}[{k!r}]", seen)]
    return []


def corpus_cases(msgtype: str | None = None) -> list[tuple[str, str, bytes]]:
    """``(msgtype, case name, CDR bytes)`` of every corpus file (of ``msgtype`` only, when given), sorted.

    A case is ``tests/display_fuzz_corpus/<package>__<type>/<what it exercises>.cdr``.
    """
    out = []
    for path in sorted(CORPUS.glob("*/*.cdr")):
        package, _, name = path.parent.name.partition("__")
        kind = f"{package}/msg/{name}"
        if msgtype is None or kind == msgtype:
            out.append((kind, path.stem, path.read_bytes()))
    return out


# ----------------------------------------------------------------------------------------------------------------
# the pipeline: decode (as the reader does), plan, frame

FPS = 10
REPLAY_S = 2.0


@dataclasses.dataclass
class Topic:
    """One fuzzed topic: its name, type and messages as (log time ns, CDR bytes)."""

    name: str
    msgtype: str
    messages: list[tuple[int, bytes]]


def topic_name(msgtype: str) -> str:
    """Camera messages share a namespace, so that images pair with their CameraInfo topic."""
    if msgtype == CAMERA_INFO:
        return "/cam/camera_info"
    if msgtype in IMAGE_TYPES:
        return "/cam/image_raw" if msgtype == IMAGE_TYPES[0] else "/cam/image_raw/compressed"
    return "/" + msgtype.rsplit("/", 1)[-1].lower()


@st.composite
def fuzzed_topic(draw: st.DrawFn, msgtype: str, most: int = 3) -> Topic:
    """1 to ``most`` fuzzed messages of ``msgtype`` at log times within the replay (or just past it)."""
    count = draw(st.integers(1, most))
    times = sorted(draw(st.lists(st.integers(0, int((REPLAY_S + 0.5) * 1e9)), min_size=count, max_size=count)))
    return Topic(topic_name(msgtype), msgtype, [(t, draw(fuzzed_cdr(msgtype))) for t in times])


def valid_topic(msgtype: str) -> Topic:
    """One valid message of ``msgtype`` at log time 0.1 s."""
    return Topic(topic_name(msgtype), msgtype, [(100_000_000, dm.cdr(base_message(msgtype), msgtype))])


def valid_topics(msgtype: str) -> list[Topic]:
    """A valid message of ``msgtype`` (with its camera partner, see :func:`topics_for`)."""
    return topics_for(msgtype, valid_topic(msgtype))


def topics_for(msgtype: str, fuzzed: Topic) -> list[Topic]:
    """``fuzzed`` and, for camera messages, a valid topic of its partner (an image's CameraInfo, a CameraInfo's
    image), so that the pairing is planned too."""
    if msgtype == CAMERA_INFO:
        return [fuzzed, valid_topic(IMAGE_TYPES[0])]
    if msgtype in IMAGE_TYPES:
        return [valid_topic(CAMERA_INFO), fuzzed]
    return [fuzzed]


def corpus_topics(msgtype: str, cdr: bytes) -> list[Topic]:
    """A corpus message as its topic at log time 0.1 s (with a camera partner, see :func:`topics_for`)."""
    return topics_for(msgtype, Topic(topic_name(msgtype), msgtype, [(100_000_000, cdr)]))


class _Source:
    """The topics of a bag, as :class:`~apollo_blender_core.session.display_reading.DisplayCollector` reads them."""

    def __init__(self, topics: list[Topic]) -> None:
        self.topics = {t.name: _TopicInfo(t.msgtype, len(t.messages)) for t in topics}


@dataclasses.dataclass
class _TopicInfo:
    msgtype: str
    expected: int


@st.composite
def display_options(draw: st.DrawFn) -> Any:
    """``DisplayOptions`` with some of the choices that change how messages are planned (decay, colouring,
    thinning, voxels, odometry, maps, cameras, trajectories); the defaults half the time."""
    from apollo_blender_core.model.colors import COLOR_MAPS
    from apollo_blender_core.planning.displays.model import COLOR_MODES, DECAY_ALL, DisplayOptions

    if draw(st.booleans()):
        return DisplayOptions()
    choices: dict[str, st.SearchStrategy[Any]] = {
        "decay_s": st.sampled_from([0.0, 0.35, DECAY_ALL]),
        "color_mode": st.sampled_from(COLOR_MODES),
        "color_map": st.sampled_from(COLOR_MAPS),
        "color_range": st.sampled_from([None, (0.0, 1.0), (-1e30, 1e30), (5.0, 5.000001)]),
        "axis": st.sampled_from(["x", "y", "z"]),
        "point_size_m": st.sampled_from([None, 0.0, 0.05]),
        "voxel_size_m": st.sampled_from([0.0, 0.05, 1e-6]),
        "max_points_per_message": st.sampled_from([20_000, 3, 1]),
        "max_points_per_topic": st.sampled_from([10_000_000, 4]),
        "time_stride_s": st.sampled_from([0.0, 0.5]),
        "odometry_keep": st.sampled_from([100, 1, 0]),
        "max_versions": st.sampled_from([16, 1]),
        "map_color_scheme": st.sampled_from(["auto", "map", "costmap", "raw"]),
        "camera_projection": st.sampled_from(["auto", "K", "P"]),
        "image_distance_m": st.sampled_from([1.0, 1e-3]),
        "trajectory_ghosts": st.sampled_from([8, 1]),
        "animate_trajectory": st.booleans(),
        "alpha": st.sampled_from([1.0, 0.0, 0.5]),
    }
    chosen = draw(st.lists(st.sampled_from(sorted(choices)), max_size=5, unique=True))
    options = DisplayOptions(**{name: draw(choices[name]) for name in chosen})
    note(f"options: {', '.join(f'{name}={getattr(options, name)!r}' for name in chosen)}")
    return options


def decode_topics(topics: list[Topic], options: Any = None, *, first_only: bool = False
                  ) -> tuple[list[Any], list[str]]:
    """Each topic decoded as the reader decodes it for ``options`` (the display collector, with the thinning of
    the options: a message that does not decode or cannot be shown is skipped and reported; ``first_only``: as
    ``apollo-blender info`` reads): its ``DisplayMessages`` and the reading's problems."""
    from apollo_blender_core.planning.displays import DisplayOptions
    from apollo_blender_core.planning.scene_plan import display_reading
    from apollo_blender_core.session.display_reading import DisplayCollector

    reading = display_reading(options or DisplayOptions(), None)
    assert reading is not None
    collector = DisplayCollector(dataclasses.replace(reading, first_only=first_only))
    source = _Source(topics)
    for topic in topics:
        kept = collector.collector(source, topic.name)  # type: ignore[arg-type]
        assert kept is not None
        for log_ns, data in topic.messages:
            kept.add(log_ns, data)
    displays = collector.displays()
    problems = collector.problems()
    for topic in topics:  # a time stride leaves messages unread, a points budget drops some read (reported)
        read = displays[topic.name]
        assert len(read.messages) + read.skipped <= read.checked <= len(topic.messages), read
        if read.skipped:
            assert any(p.startswith(f"{topic.name}:") for p in problems), (topic.name, problems)
    return [displays[t.name] for t in topics], problems


_ROBOT: Any = None


def arm_robot() -> Any:
    """The three-joint arm (``support.robots.ARM_URDF``) planned trajectories are drawn with."""
    global _ROBOT
    if _ROBOT is None:
        from apollo_blender_core.urdd.robots import load_robot
        from support.robots import ARM_URDF

        _ROBOT = load_robot(ARM_URDF)
    return _ROBOT


@dataclasses.dataclass
class Planned:
    """What the planning stages give for some fuzzed topics."""

    tracks: list[Any]
    framing_points: np.ndarray
    ground_z: float | None
    problems: list[str]


def plan_topics(topics: list[Topic], options: Any = None) -> Planned:
    """Decode, plan and frame ``topics`` with ``options`` (``DisplayOptions``, default when None; fixed frame
    ``world``, TF of :mod:`support.display_scenes`), checking what every stage must hold: nothing raises, a message
    not shown is reported, nothing planned is non-finite."""
    from apollo_blender_core.planning.displays import DisplayOptions, plan_displays
    from apollo_blender_core.planning.framing import display_points, ground_under_maps
    from support.display_scenes import frames, moving_lookup

    options = options or DisplayOptions()
    displays, problems = decode_topics(topics, options)
    stamps, numbers = frames(FPS, REPLAY_S)
    tracks = plan_displays(displays, stamps, numbers, "world", moving_lookup, 0, options, arm_robot())
    for track in tracks:
        problems += track.problems
    for track in tracks:
        counts = track.counts
        assert 0 <= counts.kept <= max(counts.messages, 1), (track.topic, counts)
        reported = sum(v for k, v in dataclasses.asdict(counts).items() if k.startswith("skipped_")
                       and k != "skipped_stride")
        if reported:  # by the reader (messages that do not decode or cannot be shown) or the planner
            assert any(p.startswith(f"{track.topic}:") for p in problems), (counts, problems)
        bad = non_finite(track.geometry, f"{track.topic} geometry")
        assert not bad, bad
        points = display_points(tracks, numbers)
    assert np.isfinite(points).all(), "framing points are not finite"
    ground = ground_under_maps(0.0, tracks)
    assert ground is None or math.isfinite(ground), ground
    return Planned(tracks, points, ground, problems)
