"""The paper's per-style setters of :class:`~apollo_blender_core.blender.robot_objects.ChainBlender`, as thin names
over its general ``set_visibility(style, ...)``, ``set_color(style, ...)`` and ``set_alpha(style, ...)``.

Every setter takes ``frame=`` (key it there); the convex decomposition ones also take ``pieces=`` (piece indices).
A link is given by index or name.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from numpy.typing import ArrayLike

LinkRef = int | str
Pieces = int | Sequence[int] | None


class StyleSetters:
    """Mixed into ChainBlender, which provides ``set_visibility``, ``set_color`` and ``set_alpha``."""

    set_visibility: Any
    set_color: Any
    set_alpha: Any

    # the paper's names: plain meshes
    def set_plain_meshes_visibility(self, visible: bool, *, frame: float | None = None) -> None:
        self.set_visibility("plain", visible, frame=frame)

    def set_link_plain_mesh_visibility(self, link: LinkRef, visible: bool, *, frame: float | None = None) -> None:
        self.set_visibility("plain", visible, links=link, frame=frame)

    def set_all_links_plain_mesh_color(self, color: ArrayLike, *, frame: float | None = None) -> None:
        self.set_color("plain", color, frame=frame)

    def set_all_links_plain_mesh_alpha(self, alpha: float, *, frame: float | None = None) -> None:
        self.set_alpha("plain", alpha, frame=frame)

    def set_link_plain_mesh_color(self, link: LinkRef, color: ArrayLike, *, frame: float | None = None) -> None:
        self.set_color("plain", color, links=link, frame=frame)

    def set_link_plain_mesh_alpha(self, link: LinkRef, alpha: float, *, frame: float | None = None) -> None:
        self.set_alpha("plain", alpha, links=link, frame=frame)

    # convex hulls
    def set_convex_hull_meshes_visibility(self, visible: bool, *, frame: float | None = None) -> None:
        self.set_visibility("convex_hull", visible, frame=frame)

    def set_link_convex_hull_mesh_visibility(self, link: LinkRef, visible: bool, *,
                                             frame: float | None = None) -> None:
        self.set_visibility("convex_hull", visible, links=link, frame=frame)

    def set_all_links_convex_hull_mesh_color(self, color: ArrayLike, *, frame: float | None = None) -> None:
        self.set_color("convex_hull", color, frame=frame)

    def set_all_links_convex_hull_mesh_alpha(self, alpha: float, *, frame: float | None = None) -> None:
        self.set_alpha("convex_hull", alpha, frame=frame)

    def set_link_convex_hull_mesh_color(self, link: LinkRef, color: ArrayLike, *,
                                        frame: float | None = None) -> None:
        self.set_color("convex_hull", color, links=link, frame=frame)

    def set_link_convex_hull_mesh_alpha(self, link: LinkRef, alpha: float, *, frame: float | None = None) -> None:
        self.set_alpha("convex_hull", alpha, links=link, frame=frame)

    # convex decomposition (pieces selectable)
    def set_convex_decomposition_meshes_visibility(self, visible: bool, *, pieces: Pieces = None,
                                                   frame: float | None = None) -> None:
        self.set_visibility("convex_decomposition", visible, pieces=pieces, frame=frame)

    def set_link_convex_decomposition_mesh_visibility(self, link: LinkRef, visible: bool, *,
                                                      pieces: Pieces = None,
                                                      frame: float | None = None) -> None:
        self.set_visibility("convex_decomposition", visible, links=link, pieces=pieces, frame=frame)

    def set_all_links_convex_decomposition_mesh_color(self, color: ArrayLike, *,
                                                      pieces: Pieces = None,
                                                      frame: float | None = None) -> None:
        self.set_color("convex_decomposition", color, pieces=pieces, frame=frame)

    def set_all_links_convex_decomposition_mesh_alpha(self, alpha: float, *,
                                                      pieces: Pieces = None,
                                                      frame: float | None = None) -> None:
        self.set_alpha("convex_decomposition", alpha, pieces=pieces, frame=frame)

    def set_link_convex_decomposition_mesh_color(self, link: LinkRef, color: ArrayLike, *,
                                                 pieces: Pieces = None,
                                                 frame: float | None = None) -> None:
        self.set_color("convex_decomposition", color, links=link, pieces=pieces, frame=frame)

    def set_link_convex_decomposition_mesh_alpha(self, link: LinkRef, alpha: float, *,
                                                 pieces: Pieces = None,
                                                 frame: float | None = None) -> None:
        self.set_alpha("convex_decomposition", alpha, links=link, pieces=pieces, frame=frame)

    # collision meshes
    def set_collision_meshes_visibility(self, visible: bool, *, frame: float | None = None) -> None:
        self.set_visibility("collision", visible, frame=frame)

    def set_link_collision_mesh_visibility(self, link: LinkRef, visible: bool, *,
                                           frame: float | None = None) -> None:
        self.set_visibility("collision", visible, links=link, frame=frame)

    def set_all_links_collision_mesh_color(self, color: ArrayLike, *, frame: float | None = None) -> None:
        self.set_color("collision", color, frame=frame)

    def set_all_links_collision_mesh_alpha(self, alpha: float, *, frame: float | None = None) -> None:
        self.set_alpha("collision", alpha, frame=frame)

    def set_link_collision_mesh_color(self, link: LinkRef, color: ArrayLike, *, frame: float | None = None) -> None:
        self.set_color("collision", color, links=link, frame=frame)

    def set_link_collision_mesh_alpha(self, link: LinkRef, alpha: float, *, frame: float | None = None) -> None:
        self.set_alpha("collision", alpha, links=link, frame=frame)
