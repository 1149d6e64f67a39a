"""TF: decoding ``tf2_msgs/msg/TFMessage`` CDR, :class:`TFBuffer`, a transform tree queryable at any time, and
:class:`NewestTF`, the tree of the newest transforms that a live view places things with. Both walk the tree the
same way (:func:`frame_path`: up from each frame to their nearest common ancestor) and read a quaternion the same
way.

Time base: every TF sample is keyed by the **log time** of its message, the session's one timeline (the
replay planner asks for transforms at log times). ``header.stamp`` is kept in :attr:`TFSamples.header_ns`.
Static transforms (``/tf_static``) hold at every time.

Between two samples of an edge the translation is interpolated linearly and the rotation by slerp. Before the
first sample of a dynamic edge its first value holds, after the last its last value (tf2 would refuse to
extrapolate; a replay wants the pose held). ``lookup`` returns None, and ``lookup_many`` None, when the two
frames are not connected.

CDR layout of one TransformStamped (little endian, after the count): ``int32 sec, uint32 nanosec,
string frame_id, string child_frame_id, float64[3] translation (8-aligned), float64[4] rotation xyzw``.
Decoding groups messages of one layout (same frames) and reads their stamps and poses as numpy columns.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

from apollo_blender_core.model.transforms import invert_transform, make_transform, unit_quaternion_to_matrix
from apollo_blender_core.session.decode.cdr_groups import length_groups, message_layout_rounds
from apollo_blender_core.session.decode.typestores import StoreArg, decode_errors, default_store, resolve_store

TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
_HEAD = struct.Struct("<iiI")  # sec, nanosec, frame_id length
_U32 = struct.Struct("<I")
_POSE = struct.Struct("<7d")
# One decoded transform: header stamp (ns), parent frame, child frame, (x, y, z, qx, qy, qz, qw).
_Transform = tuple[int, str, str, tuple[float, ...]]


@dataclass
class TFSamples:
    """Transforms as flat arrays: ``log_ns``/``header_ns`` (n,) int64, ``translation`` (n, 3) metres,
    ``rotation`` (n, 4) xyzw, ``parent``/``child`` frame names (leading slashes removed)."""

    log_ns: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    header_ns: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    parent: list[str] = field(default_factory=list)
    child: list[str] = field(default_factory=list)
    translation: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    rotation: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 4)))

    def __len__(self) -> int:
        return len(self.child)


def _frame(name: str) -> str:
    return name.lstrip("/")


def decode_tf_messages(
    datas: Sequence[bytes],
    log_ns: Sequence[int] | NDArray[np.int64],
    *,
    typestore: StoreArg = None,
    msgtype: str = "tf2_msgs/msg/TFMessage",
    problems: list[str] | None = None,
    topic: str = "",
) -> TFSamples:
    """Decode raw TFMessage CDR messages (each holding several transforms) into :class:`TFSamples`.

    Messages of one broadcaster repeat one byte layout (same frames), so they are grouped by length and by every
    byte except the stamps and poses, and each group's stamps and poses are read as numpy columns. Other messages
    are parsed one by one (rosbags as the last resort).
    """
    logs = np.asarray(log_ns, dtype=np.int64).reshape(-1)
    if len(datas) != logs.shape[0]:
        raise ValueError(f"{len(datas)} messages but {logs.shape[0]} log times")
    pieces: list[TFSamples] = []
    sources: list[NDArray[np.int64]] = []  # per piece, the message index of each sample: restores message order
    singles: list[int] = []
    for group in length_groups(datas):
        _decode_tf_group(datas, logs, group, pieces, sources, singles)
    bad = 0
    if singles:
        index: list[int] = []  # message of each transform
        transforms: list[_Transform] = []
        for i in sorted(singles):
            found = _parse_tf(datas[i])
            if found is None:
                found = _fallback_tf(datas[i], resolve_store(typestore), msgtype)
            if found is None:
                bad += 1
                continue
            transforms.extend(found)
            index.extend([i] * len(found))
        sources.append(np.array(index, dtype=np.int64))
        pose = np.array([values for _, _, _, values in transforms], dtype=np.float64).reshape(-1, 7)
        pieces.append(
            TFSamples(
                logs[np.array(index, dtype=np.intp)],
                np.array([stamp for stamp, _, _, _ in transforms], np.int64),
                [_frame(parent) for _, parent, _, _ in transforms],
                [_frame(child) for _, _, child, _ in transforms],
                pose[:, :3].copy(),
                pose[:, 3:].copy(),
            )
        )
    if bad and problems is not None:
        problems.append(f"{bad} TF message(s) on {topic or 'a TF topic'} could not be decoded: skipped")
    if not pieces:
        return TFSamples()
    if len(pieces) == 1:
        return pieces[0]
    order = np.argsort(np.concatenate(sources), kind="stable")  # message order; transforms in order within each
    parents = [f for p in pieces for f in p.parent]
    children = [f for p in pieces for f in p.child]
    return TFSamples(
        np.concatenate([p.log_ns for p in pieces])[order],
        np.concatenate([p.header_ns for p in pieces])[order],
        [parents[i] for i in order.tolist()],
        [children[i] for i in order.tolist()],
        np.concatenate([p.translation for p in pieces])[order],
        np.concatenate([p.rotation for p in pieces])[order],
    )


@dataclass(frozen=True)
class _TFLayout:
    stamps: tuple[int, ...]  # offset of each transform's (sec, nanosec)
    poses: tuple[int, ...]  # offset of each transform's 7 float64 (translation, rotation xyzw)
    parents: tuple[str, ...]
    children: tuple[str, ...]
    end: int


def _tf_layout(data: bytes) -> _TFLayout | None:
    if len(data) < 8 or data[1] != 1:
        return None
    stamps, poses, parents, children = [], [], [], []
    try:
        (count,) = _U32.unpack_from(data, 4)
        if count * 64 > len(data):
            return None
        pos = 8
        for _ in range(count):
            pos = 4 + ((pos - 4 + 3) & ~3)
            stamps.append(pos)
            _, _, flen = _HEAD.unpack_from(data, pos)
            pos += 12
            parents.append(_frame(data[pos : pos + flen - 1].decode()))
            pos += flen
            pos = 4 + ((pos - 4 + 3) & ~3)
            (clen,) = _U32.unpack_from(data, pos)
            pos += 4
            children.append(_frame(data[pos : pos + clen - 1].decode()))
            pos += clen
            pos = 4 + ((pos - 4 + 7) & ~7)
            poses.append(pos)
            pos += 56
    except (struct.error, UnicodeDecodeError):
        return None
    if pos > len(data):
        return None
    return _TFLayout(tuple(stamps), tuple(poses), tuple(parents), tuple(children), pos)


def _decode_tf_group(
    datas: Sequence[bytes],
    logs: NDArray[np.int64],
    group: NDArray[np.intp],
    pieces: list[TFSamples],
    sources: list[NDArray[np.int64]],
    singles: list[int],
) -> None:
    for layout, rows, chosen in message_layout_rounds(datas, group, _columnar_tf_layout, _same_tf_layout, singles):
        n = len(layout.stamps)
        stamp_cols = (np.array(layout.stamps)[:, None] + np.arange(8)).ravel()
        stamp = rows[:, stamp_cols].copy().view("<i4").reshape(-1, n, 2)
        header = stamp[:, :, 0].astype(np.int64) * 1_000_000_000 + stamp[:, :, 1].view("<u4").astype(np.int64)
        pose_cols = (np.array(layout.poses)[:, None] + np.arange(56)).ravel()
        pose = rows[:, pose_cols].copy().view("<f8").reshape(-1, 7)
        k = rows.shape[0]
        sources.append(np.repeat(chosen.astype(np.int64), n))
        pieces.append(
            TFSamples(
                np.repeat(logs[chosen], n),
                header.reshape(-1),
                list(layout.parents) * k,
                list(layout.children) * k,
                pose[:, :3].copy(),
                pose[:, 3:].copy(),
            )
        )


def _columnar_tf_layout(data: bytes) -> _TFLayout | None:
    """The layout of a TFMessage with at least one transform, or None (read one by one)."""
    layout = _tf_layout(data)
    return layout if layout is not None and layout.stamps else None


def _same_tf_layout(layout: _TFLayout, rows: NDArray[np.uint8], first: NDArray[np.uint8]) -> NDArray[np.bool_]:
    """Which ``rows`` share ``layout``: stamps and poses may differ, every other byte fixes the layout."""
    varying = np.zeros(layout.end, dtype=bool)
    for at in layout.stamps:
        varying[at : at + 8] = True
    for at in layout.poses:
        varying[at : at + 56] = True
    columns = np.flatnonzero(~varying)
    result: NDArray[np.bool_] = (rows[:, columns] == first[columns]).all(axis=1)
    return result


def _parse_tf(data: bytes) -> list[_Transform] | None:
    """The transforms of one little-endian TFMessage; None when it does not parse."""
    layout = _tf_layout(data)
    if layout is None:
        return None
    return [
        (sec * 1_000_000_000 + nsec, parent, child, _POSE.unpack_from(data, pose_at))
        for (sec, nsec, _), parent, child, pose_at in zip(
            (_HEAD.unpack_from(data, at) for at in layout.stamps), layout.parents, layout.children, layout.poses,
            strict=True,
        )
    ]


def _fallback_tf(data: bytes, typestore: Typestore | None, msgtype: str) -> list[_Transform] | None:
    """:func:`_parse_tf` through rosbags (big-endian or odd messages); None when it does not deserialize."""
    if typestore is None:
        typestore = default_store()
        msgtype = "tf2_msgs/msg/TFMessage"
    try:
        msg: Any = typestore.deserialize_cdr(data, msgtype)
    except decode_errors():
        return None
    found: list[_Transform] = []
    for tr in msg.transforms:
        t, q = tr.transform.translation, tr.transform.rotation
        stamp_ns = int(tr.header.stamp.sec) * 1_000_000_000 + int(tr.header.stamp.nanosec)
        found.append((stamp_ns, str(tr.header.frame_id), str(tr.child_frame_id), (t.x, t.y, t.z, q.x, q.y, q.z, q.w)))
    return found


# -- the buffer ---------------------------------------------------------------------------------------------------


@dataclass
class _Edge:
    parent: str
    stamps_ns: NDArray[np.int64]  # (n,) sorted; empty for static
    translation: NDArray[np.float64]  # (n, 3)
    rotation: NDArray[np.float64]  # (n, 4) xyzw, unit, sign-continuous
    static: bool


def _normalize_quaternions(q: NDArray[np.float64]) -> NDArray[np.float64]:
    with np.errstate(over="ignore", invalid="ignore"):  # garbage quaternions (1e300) become NaN rows, quietly
        norm = np.linalg.norm(q, axis=-1, keepdims=True)
    out = np.where(norm > 1e-12, q / np.where(norm > 1e-12, norm, 1.0), np.array([0.0, 0.0, 0.0, 1.0]))
    return np.asarray(out, dtype=np.float64)


def _slerp(q0: NDArray[np.float64], q1: NDArray[np.float64], alpha: NDArray[np.float64]) -> NDArray[np.float64]:
    """Batched slerp of (T, 4) unit quaternions by (T,) fractions (the shorter arc)."""
    dot = np.sum(q0 * q1, axis=-1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    small = sin_theta < 1e-9
    safe = np.where(small, 1.0, sin_theta)
    w0 = np.where(small, 1.0 - alpha, np.sin((1.0 - alpha) * theta) / safe)
    w1 = np.where(small, alpha, np.sin(alpha * theta) / safe)
    return _normalize_quaternions(w0[:, None] * q0 + w1[:, None] * q1)


def _matrices(translation: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.float64]:
    """(T, 3) and (T, 4) unit xyzw -> (T, 4, 4)."""
    return make_transform(unit_quaternion_to_matrix(q), translation)


def frame_chain(frame: str, parent_of: Callable[[str], str | None]) -> list[str]:
    """``[frame, parent, grandparent, ..., root]`` in a tree given by ``parent_of`` (None for a root); a loop in
    bad data stops where it closes."""
    chain = [frame]
    seen = {frame}
    while (parent := parent_of(chain[-1])) is not None:
        if parent in seen:
            break
        chain.append(parent)
        seen.add(parent)
    return chain


def frame_path(target: str, source: str, parent_of: Callable[[str], str | None]
               ) -> tuple[list[str], list[str]] | None:
    """The chains from ``target`` and from ``source`` up to their nearest common ancestor (each ends with it), in
    the tree given by ``parent_of``; None when the frames are not connected. ``T_target_source`` is the inverse of
    the product along the first times the product along the second."""
    up_source, up_target = frame_chain(source, parent_of), frame_chain(target, parent_of)
    in_target = set(up_target)
    common = next((f for f in up_source if f in in_target), None)
    if common is None:
        return None
    return up_target[: up_target.index(common) + 1], up_source[: up_source.index(common) + 1]


class TFBuffer:
    """The TF tree of a session: dynamic and static transforms, queryable at any log time.

    Each child frame has one parent (as in tf2); if a bag publishes a child under two parents, the parent with
    more samples wins and the other is listed in :attr:`problems`.
    """

    def __init__(self, dynamic: TFSamples | None = None, static: TFSamples | None = None) -> None:
        self.problems: list[str] = []
        self._edges: dict[str, _Edge] = {}
        self._frames: set[str] = set()
        self._build(static or TFSamples(), is_static=True)
        self._build(dynamic or TFSamples(), is_static=False)

    # -- construction ---------------------------------------------------------------------------------------------

    def _build(self, samples: TFSamples, *, is_static: bool) -> None:
        if len(samples) == 0:
            return
        by_child: dict[tuple[str, str], list[int]] = {}
        for i, (parent, child) in enumerate(zip(samples.parent, samples.child, strict=True)):
            by_child.setdefault((child, parent), []).append(i)
        for (child, parent), indices in sorted(by_child.items(), key=lambda item: -len(item[1])):
            if not child or child == parent:
                continue
            known = self._edges.get(child)
            if known is not None:
                if known.parent != parent:
                    self.problems.append(
                        f"TF frame {child!r} has two parents ({known.parent!r} and {parent!r}): kept {known.parent!r}"
                    )
                    continue
                if known.static and not is_static:
                    self.problems.append(f"TF frame {child!r} is published as static and dynamic: kept static")
                    continue
            idx = np.asarray(indices, dtype=np.intp)
            stamps = samples.log_ns[idx]
            order = np.argsort(stamps, kind="stable")
            idx, stamps = idx[order], stamps[order]
            rotation = _normalize_quaternions(samples.rotation[idx])
            translation = samples.translation[idx]
            if is_static:  # the latest static value holds forever
                self._edges[child] = _Edge(parent, stamps[-1:], translation[-1:], rotation[-1:], True)
            else:
                self._edges[child] = _Edge(parent, stamps, translation, rotation, False)
            self._frames.update((child, parent))

    # -- queries ----------------------------------------------------------------------------------------------------

    @property
    def frames(self) -> list[str]:
        """Every frame name (sorted)."""
        return sorted(self._frames)

    def parent(self, frame: str) -> str | None:
        """The parent of ``frame``, None for a root or an unknown frame."""
        edge = self._edges.get(_frame(frame))
        return None if edge is None else edge.parent

    def roots(self) -> list[str]:
        """Frames without a parent, the one with the most descendants first."""
        roots = [f for f in self._frames if f not in self._edges]
        size = {r: 0 for r in roots}
        for frame in self._frames:
            root = self._chain(frame)[-1]
            if root in size:
                size[root] += 1
        return sorted(roots, key=lambda r: (-size[r], r))

    def is_static(self, frame: str) -> bool:
        """Whether the edge from ``frame`` to its parent is static."""
        edge = self._edges.get(_frame(frame))
        return bool(edge and edge.static)

    def time_range(self, frame: str) -> tuple[int, int] | None:
        """(first, last) log time of the dynamic edge ``frame`` -> parent; None for static or unknown."""
        edge = self._edges.get(_frame(frame))
        if edge is None or edge.static:
            return None
        return int(edge.stamps_ns[0]), int(edge.stamps_ns[-1])

    def __len__(self) -> int:
        return len(self._frames)

    def _parent(self, frame: str) -> str | None:
        edge = self._edges.get(frame)
        return None if edge is None else edge.parent

    def _chain(self, frame: str) -> list[str]:
        """[frame, parent, grandparent, ..., root]."""
        return frame_chain(frame, self._parent)

    def _edge_at(self, child: str, stamps: NDArray[np.int64]) -> NDArray[np.float64]:
        """(T, 4, 4) T_parent_child at the stamps."""
        edge = self._edges[child]
        n = edge.stamps_ns.shape[0]
        if edge.static or n == 1:
            one = _matrices(edge.translation[:1], edge.rotation[:1])[0]
            return np.broadcast_to(one, (stamps.shape[0], 4, 4)).copy()
        hi = np.searchsorted(edge.stamps_ns, stamps, side="right")
        i1 = np.clip(hi, 1, n - 1)
        i0 = i1 - 1
        t0 = edge.stamps_ns[i0]
        span = (edge.stamps_ns[i1] - t0).astype(np.float64)
        alpha = np.where(span > 0, (stamps - t0) / np.where(span > 0, span, 1.0), 0.0)
        alpha = np.clip(alpha, 0.0, 1.0)
        translation = edge.translation[i0] + alpha[:, None] * (edge.translation[i1] - edge.translation[i0])
        rotation = _slerp(edge.rotation[i0], edge.rotation[i1], alpha)
        return _matrices(translation, rotation)

    def _to_ancestor(self, chain: list[str], stamps: NDArray[np.int64]) -> NDArray[np.float64]:
        """(T, 4, 4) T_ancestor_frame along ``chain`` (frame first, ancestor last)."""
        T = np.broadcast_to(np.eye(4), (stamps.shape[0], 4, 4)).copy()
        for child in chain[:-1]:
            T = self._edge_at(child, stamps) @ T
        return T

    def lookup_many(self, target_frame: str, source_frame: str, stamps_ns: ArrayLike) -> NDArray[np.float64] | None:
        """(T, 4, 4) ``T_target_source`` at the log times ``stamps_ns`` (T,) int64; None when not connected."""
        stamps = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
        target, source = _frame(target_frame), _frame(source_frame)
        if target == source:
            return np.broadcast_to(np.eye(4), (stamps.shape[0], 4, 4)).copy()
        if target not in self._frames or source not in self._frames:
            return None
        path = frame_path(target, source, self._parent)
        if path is None:
            return None
        target_part, source_part = path
        T_common_source = self._to_ancestor(source_part, stamps)
        T_common_target = self._to_ancestor(target_part, stamps)
        return np.asarray(invert_transform(T_common_target) @ T_common_source, dtype=np.float64)

    def lookup(self, target_frame: str, source_frame: str, stamp_ns: int) -> NDArray[np.float64] | None:
        """(4, 4) ``T_target_source`` at one log time, or None when the frames are not connected."""
        many = self.lookup_many(target_frame, source_frame, np.array([int(stamp_ns)], dtype=np.int64))
        return None if many is None else many[0]

    def __repr__(self) -> str:
        static = sum(e.static for e in self._edges.values())
        return f"TFBuffer({len(self._frames)} frames, {len(self._edges) - static} dynamic and {static} static edges)"


class NewestTF:
    """The tree of the newest transforms: one parent per child (the newest message's, as tf2), dynamic and static
    alike, each edge the newest sample fed (:meth:`feed`); what a live view places its robot, markers and displays
    with. Lookups walk the tree as :meth:`TFBuffer.lookup` does."""

    def __init__(self) -> None:
        self.edges: dict[str, tuple[str, NDArray[np.float64]]] = {}  # child -> (parent, T_parent_child)

    def feed(self, datas: Sequence[bytes]) -> None:
        """Take the transforms of raw TFMessage CDR ``datas`` (arrival order: the newest wins)."""
        samples = decode_tf_messages(datas, np.zeros(len(datas), dtype=np.int64))
        if not len(samples):
            return
        matrices = _matrices(samples.translation, _normalize_quaternions(samples.rotation))
        for parent, child, T in zip(samples.parent, samples.child, matrices, strict=True):
            if child and child != parent:
                self.edges[child] = (parent, T)

    def parent(self, frame: str) -> str | None:
        """The parent of ``frame``, None for a root or an unknown frame."""
        edge = self.edges.get(frame)
        return None if edge is None else edge[0]

    def root(self, frame: str) -> str:
        """The root of ``frame``'s tree (``frame`` itself when TF does not know it)."""
        return frame_chain(_frame(frame), self.parent)[-1]

    def _to_ancestor(self, chain: list[str]) -> NDArray[np.float64]:
        T = np.eye(4)
        for child in chain[:-1]:
            T = self.edges[child][1] @ T
        return T

    def lookup(self, target_frame: str, source_frame: str) -> NDArray[np.float64] | None:
        """(4, 4) ``T_target_source`` with the newest transforms, or None when the frames are not connected."""
        path = frame_path(_frame(target_frame), _frame(source_frame), self.parent)
        if path is None:
            return None
        T_common_target, T_common_source = (self._to_ancestor(chain) for chain in path)
        return np.asarray(invert_transform(T_common_target) @ T_common_source, dtype=np.float64)
