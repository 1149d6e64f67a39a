"""Queued per-frame primitive calls, written before Blender reads the keys.

The paper's per-frame calls (``set_line_at_frame`` & co.) only queue their arguments; the queue is written in bulk
by :func:`flush_primitives`, which runs by itself before a frame change, a render and a save through Blender
handlers. The handlers are installed on the first queued call, and removed when the interpreter exits: a Python
handler still registered when Blender tears down makes bpy 4.5 hang at exit (when its stdout is not a terminal).
"""

from __future__ import annotations

import atexit
import weakref
from typing import Any, Protocol

import bpy


class Flushable(Protocol):
    def flush(self) -> None: ...


_PENDING: weakref.WeakSet[Flushable] = weakref.WeakSet()


def flush_primitives() -> None:
    """Write every primitive set's queued per-frame calls (run automatically before frame changes, renders and
    saves)."""
    for primitive_set in list(_PENDING):
        primitive_set.flush()


def add(primitive_set: Flushable) -> None:
    """Mark ``primitive_set`` as holding queued calls (its ``flush`` runs before Blender next reads keys)."""
    if not _PENDING:
        _install_handlers()
    _PENDING.add(primitive_set)


def discard(primitive_set: Flushable) -> None:
    """``primitive_set`` has written its queue."""
    _PENDING.discard(primitive_set)


@bpy.app.handlers.persistent  # type: ignore[untyped-decorator]  # survive loading files (and factory resets)
def _flush_handler(*_args: Any) -> None:
    if _PENDING:
        flush_primitives()


_flush_handler.apollo_flush = True  # type: ignore[attr-defined]


def _handler_lists() -> tuple[Any, ...]:
    handlers = bpy.app.handlers
    return handlers.frame_change_pre, handlers.render_init, handlers.save_pre


def _install_handlers() -> None:
    """Append the flush handler to each list once (dropping copies from an earlier import of this module)."""
    for handlers in _handler_lists():
        if _flush_handler in handlers:
            continue
        for existing in [h for h in handlers if getattr(h, "apollo_flush", False)]:
            handlers.remove(existing)
        handlers.append(_flush_handler)


def remove_handlers() -> None:
    """Take the flush handler out of Blender's handler lists (it is put back on the next queued call).

    Not meant to run from inside a handler: Blender walks its lists by index, so removing an entry there would
    skip the next handler of that event.
    """
    for handlers in _handler_lists():
        for existing in [h for h in handlers if getattr(h, "apollo_flush", False)]:
            handlers.remove(existing)


# bpy registers its own teardown with atexit when it is imported, before this module: ours runs first (LIFO)
atexit.register(remove_handlers)
