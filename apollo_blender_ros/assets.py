"""Finding the files a robot description needs (meshes, and the textures/materials those meshes name), so the
recorder can embed each one once in the session (pure Python, no rclpy).

URIs are resolved at record time with ``package_paths`` first, then the ament index (``AMENT_PREFIX_PATH``), by
:func:`apollo_blender_core.urdf.resolve_mesh_uri`. Files a mesh refers to (COLLADA ``<init_from>`` images, OBJ
``mtllib`` and MTL ``map_*`` textures, glTF ``buffers``/``images``) are keyed by their URI resolved against the
mesh's URI, e.g. ``package://pr2/meshes/base.dae`` + ``color.tif`` -> ``package://pr2/meshes/color.tif``.
"""

from __future__ import annotations

import json
import posixpath
import re
import urllib.parse
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from apollo_blender_core.urdf import resolve_mesh_uri

#: Refuse to embed a single file larger than this (a URDF pointing at a huge point cloud is a mistake).
MAX_ASSET_BYTES = 512 * 1024 * 1024
_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")
_SAFE_XML = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False, recover=True)


def description_uris(urdf_xml: str) -> list[str]:
    """Every mesh and texture URI a URDF names (``<mesh filename>``, ``<texture filename>``), in file order, once.

    Raises:
        ValueError: the text is not XML at all.
    """
    try:
        root = etree.fromstring(urdf_xml.encode("utf-8"), parser=_SAFE_XML)
    except etree.XMLSyntaxError as exc:
        raise ValueError(f"robot_description is not XML: {exc}") from None
    if root is None:
        raise ValueError("robot_description is empty or not XML")
    uris: list[str] = []
    for element in root.iter("mesh", "texture"):
        uri = (element.get("filename") or "").strip()
        if uri and uri not in uris:
            uris.append(uri)
    return uris


def join_uri(base_uri: str, reference: str) -> str | None:
    """``reference`` (as written inside the file at ``base_uri``) as a URI of its own, or None if unusable.

    Absolute references (``file:///x``, ``/x``, ``package://...``) stay as they are; relative ones are resolved
    against the folder of ``base_uri``. ``data:`` URIs and references climbing out of a package give None.
    """
    ref = urllib.parse.unquote(reference.strip())
    if not ref or ref.startswith("data:"):
        return None
    if _SCHEME.match(ref) or ref.startswith("/"):
        return ref
    if base_uri.startswith("package://"):
        pkg_and_rest = base_uri[len("package://"):].lstrip("/")
        pkg, _, rest = pkg_and_rest.partition("/")
        joined = posixpath.normpath(posixpath.join(posixpath.dirname(rest), ref))
        if joined.startswith(".."):
            return None
        return f"package://{pkg}/{joined}"
    prefix = "file://" if base_uri.startswith("file://") else ""
    base = base_uri[len(prefix):]
    return prefix + posixpath.normpath(posixpath.join(posixpath.dirname(base), ref))


def referenced_files(uri: str, data: bytes) -> list[str]:
    """References to other files inside a mesh/material file, as written (not yet joined with ``uri``)."""
    suffix = posixpath.splitext(uri.lower())[1]
    refs: list[str] = []
    if suffix == ".dae":
        try:
            root = etree.fromstring(data, parser=_SAFE_XML)
        except etree.XMLSyntaxError:
            return []
        if root is None:
            return []
        for image in root.iter("{*}image"):
            for init in image.iter("{*}init_from"):
                ref_child = next(iter(init.iter("{*}ref")), None)  # COLLADA 1.5 nests the path in <ref>
                text = (ref_child.text if ref_child is not None else init.text) or ""
                if text.strip():
                    refs.append(text.strip())
    elif suffix in (".obj", ".mtl"):
        for line in data.decode("utf-8", errors="replace").splitlines():
            words = line.strip().split()
            if not words:
                continue
            is_library = words[0] == "mtllib" and suffix == ".obj"
            is_texture = words[0].startswith("map_") or words[0] in ("bump", "disp", "decal", "refl")
            if (is_library or is_texture) and len(words) > 1:
                refs.append(words[-1])  # options such as -bm 1 come before the file name
    elif suffix == ".gltf":
        try:
            doc = json.loads(data)
        except ValueError:
            return []
        for key in ("buffers", "images"):
            for item in doc.get(key, []) if isinstance(doc, dict) else []:
                if isinstance(item, dict) and isinstance(item.get("uri"), str):
                    refs.append(item["uri"])
    return list(dict.fromkeys(refs))


@dataclass
class AssetReport:
    """What one :meth:`AssetCollector.collect` call did."""

    embedded: list[tuple[str, int]] = field(default_factory=list)  # (uri, bytes)
    missing: list[str] = field(default_factory=list)
    already: int = 0

    @property
    def embedded_bytes(self) -> int:
        return sum(size for _, size in self.embedded)


class AssetCollector:
    """Resolves and embeds the files of one or more robot descriptions, each distinct URI once.

    Args:
        package_paths: ``{pkg: folder}`` searched first.
        package_roots: folders that hold packages (``<root>/<pkg>``), searched next; then the ament index.
        base_dir: folder that relative mesh paths in the URDF are relative to (None: they cannot be resolved).
    """

    def __init__(
        self,
        package_paths: Iterable[tuple[str, Path]] | Mapping[str, Path] = (),
        package_roots: Iterable[Path] = (),
        *,
        base_dir: Path | None = None,
    ) -> None:
        items = package_paths.items() if isinstance(package_paths, Mapping) else package_paths
        self.package_paths: dict[str, Path] = dict(items)
        self.package_roots = tuple(package_roots)
        self.base_dir = base_dir
        self.seen: set[str] = set()
        self.missing: list[str] = []

    def resolve(self, uri: str) -> Path | None:
        """The file ``uri`` names on this machine, or None."""
        paths: dict[str, Path] = dict(self.package_paths)
        if uri.startswith("package://") and self.package_roots:
            pkg = uri[len("package://"):].lstrip("/").partition("/")[0]
            for root in self.package_roots:
                if pkg not in paths and (root / pkg).is_dir():
                    paths[pkg] = root / pkg
        return resolve_mesh_uri(uri, package_paths=paths, base_dir=self.base_dir)

    def collect(self, urdf_xml: str, embed: Callable[[str, bytes], object]) -> AssetReport:
        """Embed (through ``embed(uri, data)``) every file ``urdf_xml`` needs that was not embedded before.

        Missing files are reported (and remembered in :attr:`missing`), never raised: a session without one mesh
        is still worth having.

        Raises:
            ValueError: ``urdf_xml`` is not XML.
        """
        report = AssetReport()
        pending = description_uris(urdf_xml)
        while pending:
            uri = pending.pop(0)
            if uri in self.seen:
                report.already += 1
                continue
            self.seen.add(uri)
            path = self.resolve(uri)
            if path is None:
                self._missing(report, uri)
                continue
            try:
                size = path.stat().st_size
                if size > MAX_ASSET_BYTES:
                    self._missing(report, uri)
                    continue
                data = path.read_bytes()
            except OSError:
                self._missing(report, uri)
                continue
            embed(uri, data)
            report.embedded.append((uri, len(data)))
            for ref in referenced_files(uri, data):
                joined = join_uri(uri, ref)
                if joined is None:
                    continue
                if joined not in self.seen and joined not in pending:
                    pending.append(joined)
        return report

    def _missing(self, report: AssetReport, uri: str) -> None:
        report.missing.append(uri)
        if uri not in self.missing:
            self.missing.append(uri)
