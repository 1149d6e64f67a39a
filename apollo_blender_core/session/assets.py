"""The files a robot description needs (meshes + the textures/materials they name), and safe extraction.

Collecting: every ``<mesh filename>`` and ``<texture filename>`` of the URDF, then, inside each file found, what
it refers to (COLLADA ``<init_from>`` images, OBJ ``mtllib``, MTL ``map_*`` maps, glTF ``buffers``/``images``),
keyed by that reference resolved against the referring file's URI: ``package://pr2/meshes/base.dae`` naming
``textures/c.png`` gives ``package://pr2/meshes/textures/c.png``. The session stores each under that URI.

Extracting: each URI maps to one relative path under the cache folder (``package://pkg/a.dae`` ->
``package/pkg/a.dae``, ``file:///x/y.stl`` -> ``file/x/y.stl``). URIs with ``..``, empty or odd components, or
whose target would pass through a symbolic link are skipped and reported, so a crafted session can never write
outside the folder. Relative references inside the extracted meshes keep working because the layout mirrors the
URIs.
"""

from __future__ import annotations

import json
import os
import posixpath
import re
import urllib.parse
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from apollo_blender_core.errors import SessionError

#: A single file larger than this is not embedded (a mesh URI pointing at something huge is a mistake).
MAX_ASSET_BYTES = 512 * 1024 * 1024
_SCHEME = re.compile(r"^(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*)://(?P<rest>.*)$")
_BAD_COMPONENT = re.compile(r"[\x00-\x1f\\]")


def description_uris(urdf_xml: str) -> list[str]:
    """Mesh and texture URIs named by a URDF, in document order, each once.

    Raises:
        SessionError: the text is not XML.
    """
    from lxml import etree

    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, recover=True)
    try:
        root = etree.fromstring(urdf_xml.encode("utf-8"), parser=parser)
    except etree.XMLSyntaxError as exc:
        raise SessionError(f"the robot description is not XML ({exc}); give a URDF (convert: --urdf)") from None
    if root is None:
        raise SessionError("the robot description is empty or not XML; give a URDF (convert: --urdf)")
    found: dict[str, None] = {}
    for element in root.iter("mesh", "texture"):
        uri = (element.get("filename") or "").strip()
        if uri:
            found[uri] = None
    return list(found)


def resolve_reference(base_uri: str, reference: str) -> str | None:
    """A reference written inside the file ``base_uri`` as a URI of its own; None for ``data:`` or ones that climb
    out of their package."""
    ref = urllib.parse.unquote(reference.strip()).replace("\\", "/")
    if not ref or ref.startswith("data:"):
        return None
    if _SCHEME.match(ref) or ref.startswith("/"):
        return ref
    match = _SCHEME.match(base_uri)
    if match and match.group("scheme") == "package":
        package, _, inner = match.group("rest").lstrip("/").partition("/")
        joined = posixpath.normpath(posixpath.join(posixpath.dirname(inner), ref))
        return None if joined == ".." or joined.startswith("../") else f"package://{package}/{joined}"
    prefix = f"{match.group('scheme')}://" if match else ""
    inner = match.group("rest") if match else base_uri
    return prefix + posixpath.normpath(posixpath.join(posixpath.dirname(inner), ref))


def file_references(uri: str, data: bytes) -> list[str]:
    """What a mesh/material file refers to, as written (DAE images, OBJ mtllib, MTL maps, glTF buffers/images)."""
    suffix = posixpath.splitext(uri.lower())[1]
    refs: list[str] = []
    if suffix == ".dae":
        from lxml import etree

        parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, recover=True, huge_tree=True)
        try:
            root = etree.fromstring(data, parser=parser)
        except etree.XMLSyntaxError:
            return []
        for image in [] if root is None else root.iter("{*}image"):
            for init in image.iter("{*}init_from"):
                nested = next(iter(init.iter("{*}ref")), None)  # COLLADA 1.5 wraps the path in <ref>
                text = ((nested.text if nested is not None else init.text) or "").strip()
                if text:
                    refs.append(text)
    elif suffix in (".obj", ".mtl"):
        for line in data.decode("utf-8", errors="replace").splitlines():
            words = line.split()
            if len(words) < 2:
                continue
            if (words[0] == "mtllib" and suffix == ".obj") or words[0].startswith("map_") or words[0] in (
                "bump",
                "disp",
                "decal",
                "refl",
            ):
                refs.append(words[-1])  # options such as "-bm 1" come before the file name
    elif suffix == ".gltf":
        try:
            doc = json.loads(data)
        except ValueError:
            return []
        for key in ("buffers", "images"):
            items = doc.get(key, []) if isinstance(doc, dict) else []
            refs.extend(item["uri"] for item in items if isinstance(item, dict) and isinstance(item.get("uri"), str))
    return list(dict.fromkeys(refs))


@dataclass
class CollectedAssets:
    """``files``: URI -> bytes of every file found; ``missing``: URIs that could not be found or read."""

    files: dict[str, bytes] = field(default_factory=dict)
    missing: list[str] = field(default_factory=list)

    @property
    def total_bytes(self) -> int:
        return sum(len(data) for data in self.files.values())


@dataclass
class AssetReport:
    """What one :meth:`AssetCollector.collect` call did: ``embedded`` (URI, bytes), ``missing`` URIs and how many
    URIs were ``already`` embedded by an earlier call."""

    embedded: list[tuple[str, int]] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    already: int = 0

    @property
    def embedded_bytes(self) -> int:
        return sum(size for _, size in self.embedded)


class AssetCollector:
    """Resolves and hands over the files of one or more robot descriptions, each distinct URI once.

    Used by the recorder (one collector for the whole recording, so a republished description embeds nothing
    new) and by :func:`collect_assets`.

    Args:
        package_paths: ``{pkg: folder}`` (or its items) searched first for ``package://`` URIs.
        package_roots: folders that hold packages (``<root>/<pkg>``), searched next; then ``AMENT_PREFIX_PATH``
            and ``ROS_PACKAGE_PATH`` (see :func:`apollo_blender_core.model.urdf.resolve_mesh_uri`).
        base_dir: the folder relative mesh paths are relative to (the URDF's folder; None: they stay missing).
    """

    def __init__(
        self,
        package_paths: Iterable[tuple[str, str | os.PathLike[str]]] | Mapping[str, str | os.PathLike[str]] = (),
        package_roots: Iterable[str | os.PathLike[str]] = (),
        *,
        base_dir: str | os.PathLike[str] | None = None,
    ) -> None:
        items = package_paths.items() if isinstance(package_paths, Mapping) else package_paths
        self.package_paths: dict[str, Path] = {pkg: Path(folder) for pkg, folder in items}
        self.package_roots = tuple(Path(root) for root in package_roots)
        self.base_dir = None if base_dir is None else Path(base_dir)
        #: URIs handed over (or found missing) so far; they are not read again, nor their references followed.
        self.seen: set[str] = set()
        #: every URI found missing so far, in the order found.
        self.missing: list[str] = []

    def resolve(self, uri: str) -> Path | None:
        """The file ``uri`` names on this machine, or None."""
        from apollo_blender_core.model.urdf import resolve_mesh_uri

        paths = self.package_paths
        if uri.startswith("package://") and self.package_roots:
            package = uri[len("package://"):].lstrip("/").partition("/")[0]
            if package not in paths:
                folder = next((root / package for root in self.package_roots if (root / package).is_dir()), None)
                if folder is not None:
                    paths = {**paths, package: folder}
        return resolve_mesh_uri(uri, package_paths=paths, base_dir=self.base_dir)

    def collect(self, urdf_xml: str, embed: Callable[[str, bytes], object]) -> AssetReport:
        """Hand every file ``urdf_xml`` needs that no earlier call handed over to ``embed(uri, data)``, following
        the references inside each file found.

        Missing or oversized files are reported (and remembered in :attr:`missing`), never raised: a session
        without one mesh is still worth having.

        Raises:
            SessionError: ``urdf_xml`` is not XML.
        """
        return self.collect_uris(description_uris(urdf_xml), embed)

    def collect_uris(self, uris: Iterable[str], embed: Callable[[str, bytes], object]) -> AssetReport:
        """:meth:`collect` for URIs already taken from a description (:func:`description_uris`)."""
        report = AssetReport()
        pending = list(uris)
        while pending:
            uri = pending.pop(0)
            if uri in self.seen:
                report.already += 1
                continue
            self.seen.add(uri)
            path = self.resolve(uri)
            try:
                if path is None or path.stat().st_size > MAX_ASSET_BYTES:
                    raise OSError
                data = path.read_bytes()
            except OSError:
                report.missing.append(uri)
                if uri not in self.missing:
                    self.missing.append(uri)
                continue
            embed(uri, data)
            report.embedded.append((uri, len(data)))
            for reference in file_references(uri, data):
                joined = resolve_reference(uri, reference)
                if joined is not None and joined not in self.seen and joined not in pending:
                    pending.append(joined)
        return report


def collect_assets(
    urdf_xml: str,
    *,
    package_paths: Mapping[str, str | os.PathLike[str]] | None = None,
    base_dir: str | os.PathLike[str] | None = None,
    skip: Mapping[str, object] | set[str] | None = None,
) -> CollectedAssets:
    """Read every file ``urdf_xml`` needs, following references inside meshes.

    Args:
        urdf_xml: the robot description.
        package_paths: ``{pkg: folder}`` searched first for ``package://`` URIs (then ``AMENT_PREFIX_PATH`` and
            ``ROS_PACKAGE_PATH``, see :func:`apollo_blender_core.model.urdf.resolve_mesh_uri`).
        base_dir: the folder relative mesh paths are relative to (the URDF's folder).
        skip: URIs already embedded (not read again, but their references are not followed either).

    Missing files are listed, never raised: a session with one mesh missing is still worth having.

    Raises:
        SessionError: ``urdf_xml`` is not XML.
    """
    collector = AssetCollector(package_paths or {}, base_dir=base_dir)
    collector.seen.update(skip or ())
    result = CollectedAssets()
    result.missing = collector.collect(urdf_xml, result.files.__setitem__).missing
    return result


def asset_relative_path(uri: str) -> PurePosixPath | None:
    """The path, relative to the extraction folder, that ``uri`` is written to; None when the URI is unsafe."""
    text = urllib.parse.unquote(uri.strip())
    match = _SCHEME.match(text)
    if match:
        scheme, rest = match.group("scheme").lower(), match.group("rest")
    elif text.startswith("/"):
        scheme, rest = "file", text
    else:
        scheme, rest = "relative", text
    if not re.fullmatch(r"[a-z][a-z0-9+.-]*", scheme):
        return None
    parts = [p for p in rest.split("/") if p not in ("", ".")]
    if not parts or any(p == ".." or _BAD_COMPONENT.search(p) or len(p) > 255 for p in parts):
        return None
    return PurePosixPath(scheme, *parts)


@dataclass
class ExtractedAssets:
    """``paths``: URI -> extracted file; ``package_paths``: ``{pkg: folder}`` resolving the ``package://`` URIs
    there (pass it to ``load_robot``); ``skipped``: (URI, reason) of unsafe entries, never written."""

    folder: Path
    paths: dict[str, Path] = field(default_factory=dict)
    package_paths: dict[str, Path] = field(default_factory=dict)
    skipped: list[tuple[str, str]] = field(default_factory=list)


def extract_assets(assets: Mapping[str, bytes], folder: str | os.PathLike[str]) -> ExtractedAssets:
    """Write session attachments under ``folder``; nothing can land outside it.

    A file that already holds the same bytes is left alone (so a cache folder is reused across runs).

    Raises:
        SessionError: ``folder`` cannot be created.
    """
    root = Path(folder)
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SessionError(f"cannot create the asset folder {root}: {exc.strerror or exc}") from None
    real_root = root.resolve()
    result = ExtractedAssets(folder=root)
    for uri, data in assets.items():
        relative = asset_relative_path(uri)
        if relative is None:
            result.skipped.append((uri, "unsafe path (.., control characters or no file name)"))
            continue
        reason = _write_inside(real_root, relative, data)
        if reason is not None:
            result.skipped.append((uri, reason))
            continue
        target = real_root.joinpath(*relative.parts)
        result.paths[uri] = target
        if relative.parts[0] == "package" and len(relative.parts) > 2:
            result.package_paths.setdefault(relative.parts[1], real_root / "package" / relative.parts[1])
    return result


def _write_inside(root: Path, relative: PurePosixPath, data: bytes) -> str | None:
    """Write ``data`` to ``root/relative`` without following links; the reason it was refused, or None."""
    current = root
    for part in relative.parts[:-1]:
        current = current / part
        if current.is_symlink():
            return f"{current} is a symbolic link"
        if current.exists() and not current.is_dir():
            return f"{current} is not a folder"
        current.mkdir(exist_ok=True)
    target = current / relative.parts[-1]
    if target.is_symlink():
        return f"{target} is a symbolic link"
    if not target.resolve().is_relative_to(root):
        return "resolves outside the asset folder"
    try:
        if target.is_file() and target.stat().st_size == len(data) and target.read_bytes() == data:
            return None
        fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_NOFOLLOW", 0), 0o644)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
    except OSError as exc:
        return f"cannot write: {exc.strerror or exc}"
    return None


def localize_description(urdf_xml: str, extracted: ExtractedAssets) -> str:
    """The URDF with every non-``package://`` mesh/texture URI that was extracted pointed at its local copy
    (``package://`` URIs resolve through :attr:`ExtractedAssets.package_paths` instead)."""
    for uri, path in extracted.paths.items():
        if not uri.startswith("package://"):
            urdf_xml = urdf_xml.replace(f'"{uri}"', f'"{path}"').replace(f"'{uri}'", f"'{path}'")
    return urdf_xml
