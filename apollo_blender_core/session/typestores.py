"""Typestores for the per-message fallback decoders, built only when a fallback needs one."""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from typing import TYPE_CHECKING, Union

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

#: a typestore, a function building one on demand, or None for :func:`default_store`
StoreArg = Union["Typestore", Callable[[], "Typestore | None"], None]


@lru_cache(maxsize=1)
def default_store() -> Typestore:
    """rosbags' ROS 2 Humble store (the standard message definitions shared by Humble..Kilted)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def resolve_store(store: StoreArg) -> Typestore | None:
    """The typestore ``store`` stands for (calling it when it is a function)."""
    if store is None or hasattr(store, "fielddefs"):
        return store  # type: ignore[return-value]
    return store()  # type: ignore[operator]
