"""rosbags typestores: the bag-specific store (distro types + the bag's own definitions) and the default one the
per-message fallback decoders use."""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping
from functools import lru_cache
from typing import TYPE_CHECKING, Any, Union

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

#: a typestore, a function building one on demand, or None for :func:`default_store`
StoreArg = Union["Typestore", Callable[[], "Typestore | None"], None]


def decode_errors() -> tuple[type[Exception], ...]:
    """What rosbags' ``deserialize_cdr`` raises on what it cannot decode: SerdeError for bad bytes, KeyError for
    a type (or the type of a field) the store does not know."""
    from rosbags.serde import SerdeError

    return (SerdeError, KeyError)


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


def ros2_store(distro: str) -> Typestore:
    """rosbags' store for a ROS 2 distro name (``humble``, ``jazzy``, ...); the latest for unknown names."""
    from rosbags.typesys import Stores, get_typestore

    store = getattr(Stores, f"ROS2_{distro.upper()}", None)
    return get_typestore(store if store is not None else Stores.LATEST)


def build_typestore(
    base: Typestore,
    definitions: dict[str, tuple[str, str]],
    *,
    extra: dict[str, Any] | None = None,
    roots: Collection[str] | None = None,
) -> Typestore:
    """``base``'s types overridden by the bag's own definitions (format, text) and ``extra`` parse trees;
    restricted to ``roots`` and what they depend on when given (registering fewer types is much faster)."""
    from rosbags.typesys import Stores, TypesysError, get_types_from_idl, get_types_from_msg, get_typestore

    typs: dict[str, Any] = dict(base.fielddefs)
    for msgtype, (fmt, text) in definitions.items():
        try:
            if fmt == "ros2msg":
                typs.update(get_types_from_msg(text, msgtype))
            else:
                sep = "=" * 80 + "\n"
                parts = text.split(sep)[1:] if text.startswith(f"{sep}IDL: ") else [text]
                for part in parts:
                    typs.update(get_types_from_idl(part.split("\n", 1)[1] if part.startswith("IDL: ") else part))
        except TypesysError:  # a definition rosbags cannot parse: keep the distro's (fallback decoding only)
            continue
    typs.update(extra or {})
    if roots is not None:
        typs = {name: typs[name] for name in with_dependencies(typs, roots)}
    store = get_typestore(Stores.EMPTY)
    store.register(typs)
    return store


def with_dependencies(typs: Mapping[str, Any], roots: Collection[str]) -> list[str]:
    """``roots`` and every type their fields name, transitively (only names present in ``typs``)."""
    from rosbags.interfaces import Nodetype

    seen: list[str] = []
    todo = [r for r in roots if r in typs]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.append(name)
        for _, (nodetype, desc) in typs[name][1]:
            if nodetype == Nodetype.NAME:
                todo.append(desc)
            elif nodetype in (Nodetype.ARRAY, Nodetype.SEQUENCE) and desc[0][0] == Nodetype.NAME:
                todo.append(desc[0][1])
    return [name for name in seen if name in typs]
