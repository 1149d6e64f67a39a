"""Reading URDF text safely: source reading, xacro expansion, a hardened XML pre-pass, urdf_parser_py parsing,
and the resolution of ``package://`` and file mesh URIs.

The pre-pass parses with lxml without entity expansion, DTD loading or network access, refuses documents that
declare entities (billion laughs, external entities) or exceed :data:`MAX_URDF_BYTES`, and drops what
urdf_parser_py 0.0.4 cannot read (``<transmission>``, ``<gazebo>``, elements and attributes with namespace
prefixes such as ``drake:``) with a warning. What remains is handed to urdf_parser_py.
"""

from __future__ import annotations

import functools
import os
import re
import threading
import urllib.parse
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lxml import etree

from apollo_blender_core.errors import OptionError, URDFError

__all__ = [
    "JOINT_TYPES",
    "MAX_URDF_BYTES",
    "ParsedURDF",
    "condense_warnings",
    "expand_xacro",
    "find_package",
    "package_path_entry",
    "package_paths_from_text",
    "parse_package_paths",
    "parse_urdf_text",
    "read_urdf_source",
    "resolve_mesh_uri",
    "sanitize_urdf",
]

#: Largest URDF text accepted, in bytes (the PR2's is ~0.5 MB).
MAX_URDF_BYTES = 64 * 1024 * 1024
JOINT_TYPES = frozenset({"fixed", "revolute", "continuous", "prismatic", "floating", "planar"})

# Children of <robot> that the robot model uses; everything else is dropped (with a warning unless harmless).
_ROBOT_CHILDREN = frozenset({"link", "joint", "material"})
_GEOMETRY_KINDS = frozenset({"box", "cylinder", "sphere", "mesh", "capsule"})
# Marks the cylinders that stand in for capsules while urdf_parser_py (which has no capsule) reads the text.
_CAPSULE_MARK = "apollo_capsule"

# urdf_parser_py keeps its error hook in a module global; parses swap it under this lock.
_PARSE_LOCK = threading.Lock()


@dataclass
class ParsedURDF:
    """The result of :func:`parse_urdf_text`.

    Attributes:
        model: the ``urdf_parser_py.urdf.Robot``.
        xml: the sanitised XML text that was parsed.
        warnings: what was dropped or repaired, one sentence each.
        capsules: ``(link name, "visual" | "collision", index)`` of geometries written as ``<capsule>``; they reach
            urdf_parser_py as cylinders of the same radius and length (``xml`` keeps them as ``<capsule>``).
    """

    model: Any
    xml: str
    warnings: list[str] = field(default_factory=list)
    capsules: set[tuple[str, str, int]] = field(default_factory=set)


def read_urdf_source(
    source: str | os.PathLike[str],
    *,
    package_paths: Mapping[str, str | os.PathLike[str]] | None = None,
    xacro_args: Mapping[str, str] | None = None,
) -> tuple[str, Path | None]:
    """Return ``(urdf xml text, path or None)`` for a URDF/xacro file path or URDF XML text.

    ``.xacro`` files are expanded with the xacro package (``$(find pkg)`` honours ``package_paths``;
    ``xacro_args`` are the ``name:=value`` arguments).

    Raises:
        URDFError: the file does not exist, is too large, or xacro fails.
    """
    if isinstance(source, str) and source.lstrip().startswith("<"):
        return source, None
    path = Path(source).expanduser()
    if not path.exists():
        raise URDFError(f"URDF file {str(path)!r} does not exist; pass a path to a .urdf/.xacro file or URDF XML text")
    if path.is_dir():
        raise URDFError(f"{str(path)!r} is a directory; pass a .urdf/.xacro file inside it, or a URDD robot folder")
    size = path.stat().st_size
    if size > MAX_URDF_BYTES:
        raise URDFError(f"URDF file {str(path)!r} is {size} bytes, over the {MAX_URDF_BYTES}-byte limit")
    if path.suffix == ".xacro":
        return expand_xacro(path, package_paths=package_paths, xacro_args=xacro_args), path.resolve()
    data = path.read_bytes()
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise URDFError(f"URDF file {str(path)!r} is not UTF-8 text ({exc}); is it a URDF at all?") from None
    if re.search(r"<xacro:(include|macro|property|arg|if|unless)\b", text):
        # xacro written to a .urdf name: expand it rather than dropping its macros.
        return expand_xacro(path, package_paths=package_paths, xacro_args=xacro_args), path.resolve()
    return text, path.resolve()


def expand_xacro(
    path: Path,
    *,
    package_paths: Mapping[str, str | os.PathLike[str]] | None = None,
    xacro_args: Mapping[str, str] | None = None,
) -> str:
    """Expand a xacro file into URDF XML text; ``xacro_args`` are its ``$(arg name)`` values.

    Raises:
        URDFError: the file declares XML entities, or xacro reports an error (its message is kept).
    """
    _refuse_entities(path.read_text(errors="replace"), str(path))
    import xacro
    import xacro.substitution_args as substitution_args

    def find(pkg: str) -> str:
        found = find_package(pkg, package_paths=package_paths, base_dir=path.parent)
        if found is None:
            raise URDFError(
                f"xacro file {str(path)!r} uses $(find {pkg}), but package {pkg!r} was not found; "
                f"pass package_paths={{{pkg!r}: '/path/to/{pkg}'}} (CLI: --package-path {pkg}=DIR)"
            )
        return str(found)

    with _PARSE_LOCK:
        saved = substitution_args._eval_find
        substitution_args._eval_find = find
        try:
            document = xacro.process_file(str(path), mappings=dict(xacro_args or {}))
            return str(document.toprettyxml(indent="  "))
        except URDFError:
            raise
        except Exception as exc:  # xacro raises XacroException, but also plain Python errors from expressions
            raise URDFError(f"xacro could not expand {str(path)!r}: {exc}") from None
        finally:
            substitution_args._eval_find = saved


def _refuse_entities(text: str, source_name: str) -> None:
    if re.search(r"<!ENTITY", text):
        raise URDFError(
            f"{source_name}: the document declares XML entities (<!ENTITY ...>), which apollo_blender refuses "
            "(they enable external-entity and billion-laughs attacks); expand them, e.g. with xacro, and remove "
            "the DOCTYPE"
        )


def sanitize_urdf(xml_text: str, source_name: str = "URDF") -> tuple[Any, list[str], set[tuple[str, str, int]]]:
    """Parse ``xml_text`` safely with lxml and drop what urdf_parser_py cannot read.

    Returns:
        ``(root lxml element, warnings, capsules)``; see :class:`ParsedURDF` for ``capsules`` (in the returned
        tree they are ``<cylinder>`` elements with a marker attribute).

    Raises:
        URDFError: not XML, entities declared, too large, the root is not ``<robot>``, an unknown joint type,
            an empty robot.
    """
    if len(xml_text) > MAX_URDF_BYTES:
        raise URDFError(f"{source_name}: {len(xml_text)} characters, over the {MAX_URDF_BYTES}-byte limit")
    if not xml_text.strip():
        raise URDFError(f"{source_name}: the text is empty; expected a <robot> document")
    _refuse_entities(xml_text, source_name)
    warnings: list[str] = []
    data = xml_text.encode("utf-8")
    parser_options: dict[str, Any] = {
        "resolve_entities": False,
        "no_network": True,
        "load_dtd": False,
        "dtd_validation": False,
        "huge_tree": False,
        "remove_comments": True,
        "remove_pis": True,
    }
    try:
        root = etree.fromstring(data, etree.XMLParser(**parser_options))
    except etree.XMLSyntaxError as exc:
        errors = list(exc.error_log) if exc.error_log else []
        undeclared = {m.group(1) for e in errors if (m := re.search(r"Namespace prefix (\S+)", e.message))}
        if not errors or any(e.domain_name != "NAMESPACE" for e in errors) or not undeclared:
            raise URDFError(
                f"{source_name} is not well-formed XML: {exc}; check the file is a URDF (or expand xacro first)"
            ) from None
        # Undeclared prefixes (drake:, ...) only: libxml2's recovery keeps them as plain names we drop below.
        root = etree.fromstring(data, etree.XMLParser(recover=True, **parser_options))
        warnings.append(
            f"{source_name}: namespace prefix(es) {', '.join(sorted(undeclared))} used without an xmlns declaration; "
            "their elements and attributes were dropped"
        )
    if root is None:
        raise URDFError(f"{source_name} is not well-formed XML; check the file is a URDF")
    docinfo = root.getroottree().docinfo
    if docinfo.internalDTD is not None and list(docinfo.internalDTD.iterentities()):
        _refuse_entities("<!ENTITY", source_name)
    default_namespace = root.nsmap.get(None)
    if default_namespace and str(root.tag).startswith("{"):
        # <robot xmlns="..."> puts every unprefixed element in that namespace: read them as plain URDF.
        for element in root.iter():
            if isinstance(element.tag, str) and element.tag.startswith(f"{{{default_namespace}}}"):
                element.tag = element.tag.split("}", 1)[1]
        etree.cleanup_namespaces(root)
        warnings.append(f"{source_name}: ignored the default XML namespace {default_namespace!r} of <robot>")
    if _local_name(root) != "robot" or _is_foreign(root):
        raise URDFError(f"{source_name}: the root element is <{root.tag}>, expected <robot>; is this an SDF or MJCF?")

    dropped: Counter[str] = Counter()
    foreign_attributes: Counter[str] = Counter()
    for child in list(root):
        if not isinstance(child.tag, str):
            root.remove(child)
            continue
        if _is_foreign(child) or child.tag not in _ROBOT_CHILDREN:
            dropped[_display_tag(child)] += 1
            root.remove(child)
    for element in root.iter():
        if not isinstance(element.tag, str):
            continue
        for sub in list(element):
            if isinstance(sub.tag, str) and _is_foreign(sub):
                dropped[_display_tag(sub)] += 1
                element.remove(sub)
        for name in list(element.attrib):
            if ":" in name or name.startswith("{"):
                foreign_attributes[name] += 1
                del element.attrib[name]
    for tag, count in sorted(dropped.items()):
        warnings.append(f"{source_name}: dropped {count} <{tag}> element(s) that the robot model does not read")
    if foreign_attributes:
        names = ", ".join(sorted(foreign_attributes))
        warnings.append(f"{source_name}: dropped namespaced attribute(s) {names}")

    links = [e for e in root if e.tag == "link"]
    if not links:
        raise URDFError(f"{source_name}: robot {root.get('name')!r} has no <link>; a URDF needs at least one link")
    for joint in (e for e in root if e.tag == "joint"):
        joint_type = joint.get("type")
        if joint_type is None:
            raise URDFError(
                f"{source_name}: joint {joint.get('name')!r} has no type attribute; add type=\"...\" with one of "
                f"{', '.join(sorted(JOINT_TYPES))}"
            )
        if joint_type not in JOINT_TYPES:
            raise URDFError(
                f"{source_name}: joint {joint.get('name')!r} has unknown type {joint_type!r}; "
                f"use one of {', '.join(sorted(JOINT_TYPES))}"
            )
    capsules: set[tuple[str, str, int]] = set()
    for link in links:
        for kind in ("visual", "collision"):
            for index, element in enumerate(e for e in link if e.tag == kind):
                for geometry in (g for g in element if g.tag == "geometry"):
                    for shape in [s for s in geometry if isinstance(s.tag, str)]:
                        if shape.tag == "capsule":
                            capsules.add((str(link.get("name")), kind, index))
                            shape.tag = "cylinder"
                            shape.set(_CAPSULE_MARK, "1")
                        elif shape.tag not in _GEOMETRY_KINDS:
                            raise URDFError(
                                f"{source_name}: link {link.get('name')!r} {kind} {index} has geometry "
                                f"<{shape.tag}>; use box, cylinder, sphere, capsule or mesh"
                            )
    if root.get("name") in (None, ""):
        warnings.append(f"{source_name}: <robot> has no name attribute; using 'robot'")
        root.set("name", "robot")
    return root, warnings, capsules


def _display_tag(element: Any) -> str:
    """``prefix:name`` for namespaced elements (not lxml's ``{uri}name``)."""
    tag = str(element.tag)
    if tag.startswith("{"):
        return f"{element.prefix}:{tag.split('}', 1)[1]}" if element.prefix else tag.split("}", 1)[1]
    return tag


def _local_name(element: Any) -> str:
    tag = str(element.tag)
    return tag.rsplit("}", 1)[-1].rsplit(":", 1)[-1]


def _is_foreign(element: Any) -> bool:
    tag = str(element.tag)
    return tag.startswith("{") or ":" in tag


def parse_urdf_text(xml_text: str, source_name: str = "URDF") -> ParsedURDF:
    """Sanitise ``xml_text`` and parse it with urdf_parser_py.

    Raises:
        URDFError: the text is not a URDF urdf_parser_py can read (its message and element path are kept).
    """
    root, warnings, capsules = sanitize_urdf(xml_text, source_name)
    marked = root.xpath(f"//cylinder[@{_CAPSULE_MARK}]")
    for element in marked:
        del element.attrib[_CAPSULE_MARK]
    for_parser = etree.tostring(root, encoding="unicode")
    for element in marked:  # the text handed out keeps <capsule>
        element.tag = "capsule"
    sanitized = etree.tostring(root, encoding="unicode")
    from urdf_parser_py import urdf as urdf_module
    from urdf_parser_py.xml_reflection import core as xml_core

    parser_messages: list[str] = []
    with _PARSE_LOCK:
        saved = xml_core.on_error
        xml_core.on_error = parser_messages.append
        try:
            model = urdf_module.URDF.from_xml_string(for_parser)
        except Exception as exc:  # urdf_parser_py raises ParseError, AssertionError, ValueError, ...
            raise URDFError(f"{source_name}: urdf_parser_py could not read the robot: {_describe(exc)}") from None
        finally:
            xml_core.on_error = saved
    for message in parser_messages:
        warnings.append(f"{source_name}: {message.strip()}")
    return ParsedURDF(model=model, xml=sanitized, warnings=warnings, capsules=capsules)


#: urdf_parser_py's note on one attribute or tag it does not read, repeated for every element that has it (a Panda
#: whose seven joints carry four friction parameters each gives 28)
_UNKNOWN_NOTE = re.compile(r'Unknown (attribute|tag) "([^"]+)" in ')


def condense_warnings(warnings: Iterable[str], *, verbose: bool = False) -> list[str]:
    """``warnings`` as shown to a person: each once, in order, with the parser's notes on unknown attributes and
    tags folded into one line where they stand (``28 URDF notes (unknown attributes D, K); --verbose lists them``),
    unless ``verbose``."""
    unique = list(dict.fromkeys(warnings))
    notes = {w: match.groups() for w in unique if (match := _UNKNOWN_NOTE.search(w))}
    if verbose or len(notes) < 2:
        return unique
    names: dict[str, dict[str, None]] = {"attribute": {}, "tag": {}}
    for kind, name in notes.values():
        names[kind][name] = None
    kinds = "; ".join(f"unknown {kind}s {', '.join(found)}" for kind, found in names.items() if found)
    line = f"{len(notes)} URDF notes ({kinds}); --verbose lists them"
    first = unique.index(next(iter(notes)))
    kept = [w for w in unique if w not in notes]
    return [*kept[:first], line, *kept[first:]]


def _describe(exc: BaseException) -> str:
    text = str(exc).strip().replace("\n", " ")
    return text or type(exc).__name__


def package_path_entry(entry: str) -> tuple[str, Path]:
    """``"pkg=dir"`` -> ``("pkg", Path("dir"))``: the one reading of a package path, whether it comes from
    ``--package-path``, an add-on field or a ROS parameter (its form only: :func:`parse_package_paths` checks the
    folder). Spaces around either side are dropped, ``~`` expands.

    Raises:
        OptionError: an entry without ``=`` or with an empty name or folder.
    """
    name, sep, folder = entry.partition("=")
    name, folder = name.strip(), folder.strip()
    if not sep or not name or not folder:
        raise OptionError(f"package path {entry!r} is not of the form PKG=DIR, e.g. ur_description=/src/ur_desc")
    return name, Path(folder).expanduser()


def parse_package_paths(entries: Iterable[str | tuple[str, Path]] | None) -> dict[str, Path]:
    """``["pkg=dir", ...]`` (or entries :func:`package_path_entry` already read) -> ``{pkg: /absolute/dir}``.

    Raises:
        OptionError: as :func:`package_path_entry`, or a folder that does not exist.
    """
    result: dict[str, Path] = {}
    for entry in entries or ():
        name, path = package_path_entry(entry) if isinstance(entry, str) else entry
        if not path.is_dir():
            text = entry if isinstance(entry, str) else f"{name}={path}"
            raise OptionError(f"package path {text!r}: folder {str(path)!r} does not exist")
        result[name] = path.resolve()
    return result


def package_paths_from_text(text: str) -> dict[str, Path]:
    """``"pkg=dir; other=dir2"`` (``;``, commas or new lines between entries; the form of an add-on field or a
    one-string ROS parameter) -> ``{pkg: Path(dir)}``.

    Raises:
        OptionError: as :func:`package_path_entry`.
    """
    return parse_package_paths(item for item in re.split(r"[;,\n]", text) if item.strip())


def find_package(
    pkg: str,
    *,
    package_paths: Mapping[str, str | os.PathLike[str]] | None = None,
    base_dir: str | os.PathLike[str] | None = None,
) -> Path | None:
    """The folder of ROS package ``pkg``, or None.

    Search order: ``package_paths``, then ``$AMENT_PREFIX_PATH/<prefix>/share/<pkg>``, then ``$ROS_PACKAGE_PATH``
    entries (the entry itself when it is named ``pkg``, ``<entry>/<pkg>``, or a ``<pkg>`` folder with a
    ``package.xml`` one or two levels further down), then upward from ``base_dir``
    for a folder named ``pkg`` (the folder itself or a child of an ancestor).
    """
    for folder in _package_candidates(pkg, package_paths, base_dir):
        if folder.is_dir():
            return folder
    return None


def _package_candidates(
    pkg: str,
    package_paths: Mapping[str, str | os.PathLike[str]] | None,
    base_dir: str | os.PathLike[str] | None,
) -> Iterator[Path]:
    if package_paths and pkg in package_paths:
        yield Path(package_paths[pkg])
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        yield Path(prefix) / "share" / pkg
    for entry in filter(None, os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep)):
        entry_path = Path(entry)
        if entry_path.name == pkg:
            yield entry_path
        yield entry_path / pkg
        yield from _nested_packages(entry, pkg)
    if base_dir is not None:
        start = Path(base_dir).resolve()
        for folder in (start, *start.parents):
            if folder.name == pkg:
                yield folder
            yield folder / pkg


@functools.lru_cache(maxsize=512)
def _nested_packages(entry: str, pkg: str) -> tuple[Path, ...]:
    """``<pkg>`` folders holding a package.xml one or two levels below a ROS_PACKAGE_PATH entry (cached: globbing a
    large workspace once per mesh would be slow). ROS 1 searches entries recursively; this covers src/<repo>/<pkg>.
    """
    root = Path(entry)
    found = [*root.glob(f"*/{pkg}/package.xml"), *root.glob(f"*/*/{pkg}/package.xml")]
    return tuple(sorted(path.parent for path in found))


_PACKAGE_URI = re.compile(r"^package://+(?P<pkg>[^/]+)/(?P<rest>.*)$")


def resolve_mesh_uri(
    uri: str,
    *,
    package_paths: Mapping[str, str | os.PathLike[str]] | None = None,
    base_dir: str | os.PathLike[str] | None = None,
) -> Path | None:
    """The existing file a URDF mesh ``uri`` names, or None when it cannot be found.

    Accepted forms: ``package://pkg/rest`` and ``package:///pkg/rest`` (searched as in :func:`find_package`,
    the first candidate folder holding ``rest`` wins), ``file:///abs/path`` and ``file://rel/path``, absolute
    paths, and paths relative to ``base_dir`` (the URDF's folder). Other schemes (``http://``, ``model://``)
    give None.
    """
    text = uri.strip()
    match = _PACKAGE_URI.match(text)
    if match:
        rest = urllib.parse.unquote(match.group("rest"))
        for folder in _package_candidates(match.group("pkg"), package_paths, base_dir):
            candidate = folder / rest
            if candidate.is_file():
                return candidate.resolve()
        return None
    if text.startswith("file://"):
        text = urllib.parse.unquote(text[len("file://"):])
    elif re.match(r"^[A-Za-z][A-Za-z0-9+.-]*://", text):
        return None
    path = Path(text).expanduser()
    if not path.is_absolute():
        if base_dir is None:
            return None
        path = Path(base_dir) / path
    return path.resolve() if path.is_file() else None
