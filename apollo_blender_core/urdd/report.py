"""What a URDD build made and skipped (:class:`BuildReport`), and the one line every command prints when a robot's
meshes are not found (:func:`missing_meshes_line`)."""

from __future__ import annotations

from collections.abc import Container, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from apollo_blender_core.model.elements import Collision, Geometry, Visual
    from apollo_blender_core.model.robot import Robot

MESHES_NOT_FOUND = "its mesh files were not found"
"""The reason a link's plain mesh is skipped when every mesh of its visuals is missing."""


def mesh_geometries(robot: Robot) -> Iterator[Geometry]:
    """The mesh geometry of each distinct mesh URI of the robot's visuals and collisions, in URDF order."""
    seen: set[str] = set()
    for link in robot.links:
        elements: tuple[Visual | Collision, ...] = (*link.visuals, *link.collisions)
        for element in elements:
            uri = element.geometry.uri
            if element.geometry.kind == "mesh" and uri and uri not in seen:
                seen.add(uri)
                yield element.geometry


def mesh_uris(robot: Robot) -> list[str]:
    """Each distinct mesh URI of the robot's visuals and collisions, in URDF order."""
    return [str(geometry.uri) for geometry in mesh_geometries(robot)]


def missing_meshes_line(robot_name: str, missing: Sequence[str], total: int) -> str | None:
    """``robot 'NAME': N of M meshes not found (first: URI); pass --package-path PKG=DIR``, or None when every
    mesh was found. ``missing``: the URIs not found, in URDF order; ``total``: the robot's distinct mesh URIs."""
    if not missing:
        return None
    return (f"robot {robot_name!r}: {len(missing)} of {total} meshes not found (first: {missing[0]}); "
            "pass --package-path PKG=DIR")


def robot_missing_meshes_line(robot: Robot, attached: Container[str] = ()) -> str | None:
    """:func:`missing_meshes_line` of a loaded robot: its unresolved mesh URIs, less those in ``attached`` (the
    URIs a session carries)."""
    missing = [uri for uri in robot.missing_meshes if uri not in attached]
    return missing_meshes_line(robot.name, missing, len(mesh_uris(robot)))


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
        visual_links: links with at least one visual.
        plain_links, hull_links, decomposition_links: links that got each mesh kind (``plain_links``: the links
            that have geometry in the URDD).
        decomposition_pieces: convex pieces written over all links.
        cache_hits, cache_misses: decompositions read from / added to the cache.
        decomposition: library, version and parameters, or None when decompositions were not made.
        meshes_total, missing_meshes: the robot's distinct mesh URIs, and those not found.
        meshes_written: whether mesh files were written (``meshes=True``).
        skipped: what could not be made, per link, and why.
        warnings: the robot model's loading warnings and the build's own notes.
        seconds: wall time per stage (``"robot"``, ``"meshes"``, ``"decomposition"``, ``"total"``).
    """

    name: str
    directory: Path
    n_links: int
    num_dofs: int
    visual_links: int = 0
    plain_links: int = 0
    hull_links: int = 0
    decomposition_links: int = 0
    decomposition_pieces: int = 0
    cache_hits: int = 0
    cache_misses: int = 0
    decomposition: dict[str, object] | None = None
    meshes_total: int = 0
    missing_meshes: list[str] = field(default_factory=list)
    meshes_written: bool = True
    skipped: list[SkippedItem] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)
    reused: bool = False

    def geometry_line(self) -> str:
        """``built NAME: G of L links have geometry (...)``: how many links the URDD draws, and why not the rest."""
        lost = sum(1 for s in self.skipped if s.what == "plain" and s.reason == MESHES_NOT_FOUND)
        counts = {
            "lost to missing meshes": lost,
            "with unusable meshes": self.visual_links - self.plain_links - lost,
            "have no visual": self.n_links - self.visual_links,
        }
        reasons = [f"{n} {why}" for why, n in counts.items() if n]
        if not self.meshes_written:
            reasons = ["mesh files not written"]
        verb = "reused" if self.reused else "built"
        return (f"{verb} {self.name}: {self.plain_links} of {self.n_links} links have geometry"
                + (f" ({', '.join(reasons)})" if reasons else ""))

    def summary(self, *, verbose: bool = False) -> str:
        """A few human-readable lines; the missing meshes in one line, the links with geometry last; the URDF
        parser's notes counted in one line unless ``verbose`` (see ``model.urdf.condense_warnings``)."""
        from apollo_blender_core.model.urdf import condense_warnings

        lines = [
            f"URDD {self.name!r} {'up to date in' if self.reused else 'written to'} {self.directory}",
            f"  {self.n_links} links, {self.num_dofs} DoFs; plain meshes {self.plain_links}, hulls {self.hull_links}, "
            f"decompositions {self.decomposition_links} ({self.decomposition_pieces} pieces; cache: "
            f"{self.cache_hits} hits, {self.cache_misses} new)",
        ]
        if self.seconds:
            lines.append("  time: " + ", ".join(f"{k} {v:.2f} s" for k, v in self.seconds.items()))
        # what the missing-meshes line and the geometry count already say is not repeated per mesh or per link
        lines.extend(f"  skipped {s.what} of link {s.link!r}: {s.reason}" for s in self.skipped
                     if s.reason != MESHES_NOT_FOUND)
        lines.extend(f"  note: {w}" for w in condense_warnings(self.warnings, verbose=verbose)
                     if not any(f"mesh {uri!r}" in w for uri in self.missing_meshes))
        missing = missing_meshes_line(self.name, self.missing_meshes, self.meshes_total)
        if missing is not None:
            lines.append(f"warning: {missing}")
        lines.append(self.geometry_line())
        return "\n".join(lines)
