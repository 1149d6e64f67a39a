"""RViz's marker actions (pure): the one definition that replay's planner and the live view both apply.

- An ADD (or the deprecated MODIFY) of a known type is a new version of the marker ``(topic, ns, id)``: it replaces
  the version before and lives ``lifetime`` from its arrival (zero: until it is replaced or deleted), so a marker
  re-sent starts its lifetime again.
- A DELETE ends the marker's version; a DELETEALL ends every marker of its topic, only those of its ``ns`` when
  that is set.
- A row with an unknown action, or an ADD of an unknown type, is skipped (reported once per topic and value): the
  version before it stays.

:func:`marker_actions` sorts the rows of one message (or of several) into these, :func:`lifetime_ends` gives each
version's end and :func:`deleteall_reaches` the markers a DELETEALL ends. The replay planner applies them to a whole
session in columns (:mod:`.planner`, :func:`.frame_stage.version_ends`), the live view as each message arrives
(:mod:`apollo_blender_core.live.marker_mirror`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.planning.markers.model import ADD, DELETE, DELETEALL, MODIFY_DEPRECATED, TYPE_NAMES
from apollo_blender_core.planning.markers.shapes import Reporter
from apollo_blender_core.session.decode.marker_events import MarkerBlock

FOREVER_NS = int(np.iinfo(np.int64).max)  # the end of a version without a lifetime
_N_TYPES = len(TYPE_NAMES)


@dataclass(frozen=True)
class MarkerActions:
    """What each row of a :class:`MarkerBlock` does, as (k,) bool columns (a row is in at most one; a row in none
    is skipped): ``versions`` a new version (ADD/MODIFY of a known type), ``deletes`` a DELETE, ``deletealls`` a
    DELETEALL."""

    versions: NDArray[np.bool_]
    deletes: NDArray[np.bool_]
    deletealls: NDArray[np.bool_]

    @property
    def all_versions(self) -> bool:
        """Whether every row is a new version (nothing is deleted or skipped)."""
        return bool(self.versions.all())


def marker_actions(topic: str, block: MarkerBlock, report: Reporter) -> MarkerActions:
    """The action of every row of ``block`` (markers of ``topic``); rows that are skipped are reported to
    ``report`` once per topic and value."""
    types, actions = block.types, block.actions
    known = (types >= 0) & (types < _N_TYPES)
    adds = (actions == ADD) | (actions == MODIFY_DEPRECATED)
    deletes, deletealls = actions == DELETE, actions == DELETEALL
    valid = adds | deletes | deletealls
    if not (known | ~adds).all() or not valid.all():
        _report_skipped(topic, block, known, adds, valid, report)
    return MarkerActions(adds & known, deletes, deletealls)


def _report_skipped(topic: str, block: MarkerBlock, known: NDArray[np.bool_], adds: NDArray[np.bool_],
                    valid: NDArray[np.bool_], report: Reporter) -> None:
    for i in np.flatnonzero(~valid | (adds & ~known)).tolist():
        action, marker_type = int(block.actions[i]), int(block.types[i])
        name = f"marker {block.ns[i]!r}/{int(block.ids[i])} on {topic}"
        if not valid[i]:
            report.once(f"action:{topic}:{action}", f"{name}: unknown action {action}, ignored "
                        "(ADD/MODIFY=0, DELETE=2, DELETEALL=3)")
        else:
            report.once(f"type:{topic}:{marker_type}",
                        f"{name}: unknown marker type {marker_type}, skipped "
                        f"(known: {', '.join(f'{k}={v}' for k, v in TYPE_NAMES.items())})")


def lifetime_ends(arrived_ns: ArrayLike, lifetime_ns: ArrayLike) -> NDArray[np.int64]:
    """(k,) int64 where versions that arrived at ``arrived_ns`` (k,) end by their ``lifetime_ns`` (k,):
    ``FOREVER_NS`` for a lifetime of zero (or less)."""
    arrived = np.asarray(arrived_ns, dtype=np.int64)
    lifetime = np.asarray(lifetime_ns, dtype=np.int64)
    ends: NDArray[np.int64] = np.where(lifetime > 0, arrived + lifetime, FOREVER_NS).astype(np.int64)
    return ends


def deleteall_reaches(deleteall_ns: str, namespaces: Sequence[str] | NDArray[np.object_]) -> NDArray[np.bool_]:
    """Which markers of a DELETEALL's topic, of ``namespaces`` (n,), it ends: all of them, or those in its
    ``deleteall_ns`` when that is set."""
    found = np.asarray(namespaces, dtype=object)
    if not deleteall_ns:
        return np.ones(found.shape, dtype=bool)
    reached: NDArray[np.bool_] = found == deleteall_ns
    return reached
