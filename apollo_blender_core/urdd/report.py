"""What a URDD build made and skipped: :class:`BuildReport`."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class SkippedItem:
    """Something a build could not make: ``what`` is a mesh kind (``"plain"``, ``"convex_hull"``, ...)."""

    link: str
    what: str
    reason: str


@dataclass
class BuildReport:
    """What :func:`build_urdd` wrote.

    Attributes:
        name, directory: the robot's name and folder (``<root>/<name>``).
        plain_links, hull_links, decomposition_links: links that got each mesh kind.
        decomposition_pieces: convex pieces written over all links.
        cache_hits, cache_misses: decompositions read from / added to the cache.
        decomposition: library, version and parameters, or None when decompositions were not made.
        skipped: what could not be made, per link, and why.
        warnings: the robot model's loading warnings and the build's own notes.
        seconds: wall time per stage (``"robot"``, ``"meshes"``, ``"decomposition"``, ``"total"``).
    """

    name: str
    directory: Path
    n_links: int
    num_dofs: int
    plain_links: int = 0
    hull_links: int = 0
    decomposition_links: int = 0
    decomposition_pieces: int = 0
    cache_hits: int = 0
    cache_misses: int = 0
    decomposition: dict[str, Any] | None = None
    skipped: list[SkippedItem] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)
    reused: bool = False

    def summary(self) -> str:
        """A few human-readable lines."""
        lines = [
            f"URDD {self.name!r} {'up to date in' if self.reused else 'written to'} {self.directory}",
            f"  {self.n_links} links, {self.num_dofs} DoFs; plain meshes {self.plain_links}, hulls {self.hull_links}, "
            f"decompositions {self.decomposition_links} ({self.decomposition_pieces} pieces; cache: "
            f"{self.cache_hits} hits, {self.cache_misses} new)",
            "  time: " + ", ".join(f"{k} {v:.2f} s" for k, v in self.seconds.items()),
        ]
        lines.extend(f"  skipped {s.what} of link {s.link!r}: {s.reason}" for s in self.skipped)
        lines.extend(f"  note: {w}" for w in self.warnings)
        return "\n".join(lines)
