"""Building a URDD from a URDF: ``build_urdd(source, root)`` writes ``<root>/<name>/`` with every module.

What is written, module by module, is documented in ``docs/urdd.md``. The layout is the ``apollo-rust``
generation's, so ``apollo-toolbox-py`` 0.0.13 loads it. A link whose mesh is broken or degenerate gets what can be
computed; :class:`BuildReport` lists what was skipped and why.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import time
from collections.abc import Iterable, Mapping
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import apollo_blender_core.urdd.decompose as dec
from apollo_blender_core.errors import MeshError, URDDError
from apollo_blender_core.model.link_meshes import link_visual_mesh
from apollo_blender_core.model.loading import load_urdf_robot
from apollo_blender_core.model.meshes import MeshData, crease_shaded
from apollo_blender_core.model.robot import Robot
from apollo_blender_core.progress import Progress
from apollo_blender_core.urdd.glb import write_mesh
from apollo_blender_core.urdd.layout import bounds_layout, chain_layout, connections_layout, dof_layout
from apollo_blender_core.urdd.read import folder_name
from apollo_blender_core.urdd.report import MESHES_NOT_FOUND, BuildReport, SkippedItem, mesh_uris
from apollo_blender_core.urdd.schema import MESH_FORMATS, MESH_MODULE_FOLDERS, MODULE_VERSIONS
from apollo_blender_core.urdd.stamp import BUILD_STAMP, collada_images, input_key, read_stamp, write_stamp
from apollo_blender_core.urdd.urdf_json import robot_to_urdf_module


def build_urdd(
    source: str | os.PathLike[str] | Robot,
    root: str | os.PathLike[str],
    *,
    package_paths: Mapping[str, str | os.PathLike[str]] | None = None,
    name: str | None = None,
    decomposition: bool = True,
    jobs: int | None = None,
    progress: bool = True,
    cache_dir: str | os.PathLike[str] | bool | None = True,
    force: bool = False,
    meshes: bool = True,
) -> BuildReport:
    """Write the URDD of a robot to ``<root>/<name>/``.

    Args:
        source: a URDF/xacro path, robot_description XML text, or a loaded ``Robot``.
        root: the resources root (created if needed); an existing robot folder of that name is rewritten.
        package_paths: ROS package name -> folder, for ``package://`` URIs.
        name: the robot folder's name; default the URDF ``<robot name>``.
        decomposition: also make convex decompositions (the slow step).
        jobs: worker processes for decompositions; default one per CPU core.
        progress: show the progress of the mesh and decomposition stages on stderr
            (:class:`~apollo_blender_core.progress.Progress`).
        cache_dir: decomposition cache folder; True for :func:`decompose.default_cache_dir`, None/False for none.
        meshes: write mesh files (plain, hulls, originals); False writes the kinematic modules and empty mesh
            modules only (fast; decompositions are then skipped too).
        force: rebuild even when the folder already holds a build of the same inputs (URDF text, mesh file
            contents, options and versions); otherwise such a rebuild returns at once.

    Raises:
        URDFError: the source cannot be loaded. URDDError: the folder cannot be written.
    """
    started = time.perf_counter()
    robot = source if isinstance(source, Robot) else load_urdf_robot(source, package_paths=package_paths)
    robot_name = folder_name(name or robot.name)
    root_path = Path(root).expanduser()
    folder = root_path / robot_name
    report = BuildReport(name=robot_name, directory=folder, n_links=len(robot.links), num_dofs=0,
                         visual_links=sum(1 for link in robot.links if link.visuals),
                         meshes_total=len(mesh_uris(robot)), missing_meshes=list(robot.missing_meshes),
                         meshes_written=meshes)
    report.warnings.extend(robot.warnings)
    report.seconds["robot"] = time.perf_counter() - started
    decomposition = decomposition and meshes
    build_key = input_key(robot, robot_name, decomposition, meshes)
    if not force:
        previous = read_stamp(folder, build_key)
        if previous is not None:
            previous.seconds = {"total": time.perf_counter() - started}
            return previous
    try:
        (folder / BUILD_STAMP).unlink(missing_ok=True)  # a build cut short leaves no stamp
        folder.mkdir(parents=True, exist_ok=True)
        _clear_modules(folder)
        _write_kinematic_modules(robot, folder, report)
        if robot.urdf_xml:
            (folder / f"{robot_name}.urdf").write_text(robot.urdf_xml, encoding="utf-8")
        stage = time.perf_counter()
        link_meshes = _write_mesh_modules(robot, root_path, folder, report, progress, meshes)
        report.seconds["meshes"] = time.perf_counter() - stage
        stage = time.perf_counter()
        cache = dec.default_cache_dir() if cache_dir is True else (Path(cache_dir) if cache_dir else None)
        _write_decomposition_module(
            robot, root_path, folder, link_meshes, report, decomposition, jobs, progress, cache
        )
        report.seconds["decomposition"] = time.perf_counter() - stage
    except OSError as exc:
        raise URDDError(f"cannot write URDD {robot_name!r} under {root_path}: {exc}") from None
    report.seconds["total"] = time.perf_counter() - started
    write_stamp(folder, build_key, report)
    return report


# --- kinematic modules -------------------------------------------------------------------------------------------


def _write_module(folder: Path, module: str, content: Any, extra: Mapping[str, Any] | None = None) -> None:
    module_dir = folder / module
    module_dir.mkdir(parents=True, exist_ok=True)
    (module_dir / "VERSION").write_text(MODULE_VERSIONS[module], encoding="utf-8")
    data = dict(content)
    if extra:
        data.update(extra)
    (module_dir / "module.json").write_text(json.dumps(data, separators=(",", ":")), encoding="utf-8")


def _clear_modules(folder: Path) -> None:
    """Remove the modules a previous build wrote here (only ours: other folders are left alone)."""
    for module in MODULE_VERSIONS:
        path = folder / module
        if path.is_dir():
            shutil.rmtree(path)


def _write_kinematic_modules(robot: Robot, folder: Path, report: BuildReport) -> None:
    dof = dof_layout(robot)
    chain = chain_layout(robot)
    report.num_dofs = dof["num_dofs"]
    _write_module(folder, "urdf_module", robot_to_urdf_module(robot))
    _write_module(folder, "dof_module", dof)
    _write_module(folder, "chain_module", chain)
    _write_module(folder, "connections_module", connections_layout(chain))
    _write_module(folder, "bounds_module", bounds_layout(robot, dof))


# --- mesh modules ------------------------------------------------------------------------------------------------


def _link_file_names(link_names: Iterable[str]) -> list[str]:
    """File-system-safe, unique stems per link."""
    used: set[str] = set()
    out = []
    for name in link_names:
        stem = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip(".") or "link"
        candidate, k = stem, 1
        while candidate.lower() in used:
            k += 1
            candidate = f"{stem}_{k}"
        used.add(candidate.lower())
        out.append(candidate)
    return out


def _copy_collada_images(source: Path, target_dir: Path) -> None:
    """Copy the images a COLLADA file names by a relative path beside it, so the copy keeps its textures."""
    try:
        data = source.read_bytes()
    except OSError:
        return
    for name in collada_images(data):
        image = source.parent / name
        destination = target_dir / name
        if image.is_file() and not destination.exists():
            destination.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(image, destination)


def _relative(root: Path, path: Path) -> str:
    return path.relative_to(root).as_posix()


def _write_every_format(mesh: MeshData, module_folder: Path, name: str, root: Path) -> list[tuple[str, str]]:
    """Write ``mesh`` as ``module_folder/meshes/<fmt>/<name>.<fmt>`` in every URDD mesh format; ``(fmt, path
    relative to root)`` of each file, in :data:`MESH_FORMATS` order."""
    written: list[tuple[str, str]] = []
    for fmt in MESH_FORMATS:
        path = module_folder / "meshes" / fmt / f"{name}.{fmt}"
        write_mesh(mesh, path)
        written.append((fmt, _relative(root, path)))
    return written


def _mean_rgba(mesh: MeshData) -> NDArray[np.float32] | None:
    if mesh.rgba is not None:
        return mesh.rgba
    if mesh.colors is not None and len(mesh.colors):
        return np.asarray(mesh.colors.mean(axis=0), dtype=np.float32)
    return None


def _piece_mesh(
    vertices: NDArray[np.float64], faces: NDArray[np.int64], rgba: NDArray[np.float32] | None
) -> MeshData:
    mesh = crease_shaded(vertices, faces)
    return mesh if rgba is None else mesh.with_uniform_color(rgba)


def _write_mesh_modules(
    robot: Robot, root: Path, folder: Path, report: BuildReport, progress: bool, enabled: bool
) -> list[MeshData | None]:
    """Original copies, plain meshes and hulls; returns each link's plain mesh (None where it has none)."""
    stems = _link_file_names(robot.link_names)
    original_dir = folder / MESH_MODULE_FOLDERS["original"] / "meshes"
    copied: dict[Path, Path] = {}
    original_paths: list[list[str]] = []
    plain: dict[str, list[str | None]] = {fmt: [] for fmt in MESH_FORMATS}
    hull: dict[str, list[str | None]] = {fmt: [] for fmt in MESH_FORMATS}
    meshes: list[MeshData | None] = []
    hull_note_done = False
    if not enabled:
        report.warnings.append("mesh files were not written (meshes disabled)")
    links = robot.links if enabled else ()
    bar = Progress(len(links), desc=f"{report.name}: meshes", unit="link", enabled=progress)
    for index, link in enumerate(bar.iterate(links)):
        # originals: the visual mesh files as they are, one copy per distinct source file
        link_originals: list[str] = []
        for visual in link.visuals:
            path = visual.geometry.path
            if visual.geometry.kind != "mesh" or path is None or not Path(path).is_file():
                continue
            source = Path(path).resolve()
            if source not in copied:
                target = original_dir / source.name
                k = 1
                while target in copied.values():
                    k += 1
                    target = original_dir / f"{source.stem}_{k}{source.suffix}"
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(source, target)
                copied[source] = target
                if source.suffix.lower() == ".dae":
                    _copy_collada_images(source, target.parent)
            link_originals.append(_relative(root, copied[source]))
        original_paths.append(link_originals)
        # plain: every visual merged in the link frame
        mesh: MeshData | None = None
        if link.visuals:
            try:
                mesh = link_visual_mesh(robot, index)
            except MeshError as exc:  # a broken mesh file costs this link its meshes, not the build
                report.skipped.append(SkippedItem(link.name, "plain", f"{type(exc).__name__}: {exc}"))
            else:
                if mesh is None:
                    lost = any(visual.geometry.uri in robot.missing_meshes for visual in link.visuals)
                    why = MESHES_NOT_FOUND if lost else "no visual mesh could be loaded"
                    report.skipped.append(SkippedItem(link.name, "plain", why))
        meshes.append(mesh)
        if mesh is None:
            for fmt in MESH_FORMATS:
                plain[fmt].append(None)
                hull[fmt].append(None)
            continue
        for fmt, relative in _write_every_format(mesh, folder / MESH_MODULE_FOLDERS["plain"], stems[index], root):
            plain[fmt].append(relative)
        report.plain_links += 1
        # convex hull
        reason = dec.flatness_reason(mesh.vertices, mesh.faces)
        hull_mesh = None
        if reason is None:
            try:
                hull_vertices, hull_faces = dec.convex_hull(mesh.vertices)
                hull_mesh = _piece_mesh(hull_vertices, hull_faces, _mean_rgba(mesh))
            except ImportError:
                reason = "scipy is not installed (pip install scipy)"
                if not hull_note_done:
                    report.warnings.append("convex hulls need scipy, which is not installed: hulls were skipped")
                    hull_note_done = True
            except dec.NoVolumeError as exc:
                reason = str(exc)
        if hull_mesh is None:
            report.skipped.append(SkippedItem(link.name, "convex_hull", str(reason)))
            for fmt in MESH_FORMATS:
                hull[fmt].append(None)
            continue
        hull_folder = folder / MESH_MODULE_FOLDERS["convex_hull"]
        for fmt, relative in _write_every_format(hull_mesh, hull_folder, stems[index], root):
            hull[fmt].append(relative)
        report.hull_links += 1
    if not enabled:
        original_paths = [[] for _ in robot.links]
        meshes = [None for _ in robot.links]
        for fmt in MESH_FORMATS:
            plain[fmt] = [None for _ in robot.links]
            hull[fmt] = [None for _ in robot.links]
    _write_module(folder, MESH_MODULE_FOLDERS["original"], {"link_mesh_relative_paths": original_paths})
    _write_module(
        folder, MESH_MODULE_FOLDERS["plain"], {f"{fmt}_link_mesh_relative_paths": plain[fmt] for fmt in MESH_FORMATS}
    )
    _write_module(
        folder,
        MESH_MODULE_FOLDERS["convex_hull"],
        {f"{fmt}_link_mesh_relative_paths": hull[fmt] for fmt in MESH_FORMATS},
    )
    return meshes


def _write_decomposition_module(
    robot: Robot,
    root: Path,
    folder: Path,
    meshes: list[MeshData | None],
    report: BuildReport,
    enabled: bool,
    jobs: int | None,
    progress: bool,
    cache_dir: Path | None,
) -> None:
    n = len(robot.links)
    paths: dict[str, list[list[str]]] = {fmt: [[] for _ in range(n)] for fmt in MESH_FORMATS}
    parameters = dict(dec.VHACD_PARAMETERS)
    version = dec.library_version()
    extra: dict[str, Any] = {}
    if not enabled:
        if meshes and any(mesh is not None for mesh in meshes):
            report.warnings.append("convex decompositions were not made (decomposition disabled)")
    elif version is None:
        report.warnings.append(
            "convex decompositions were skipped: the vhacdx package is not installed "
            "(pip install vhacdx, or apollo_blender[decompose])"
        )
    else:
        report.decomposition = {"library": dec.DECOMPOSITION_LIBRARY, "version": version, "parameters": parameters}
        extra["decomposition"] = report.decomposition
        stems = _link_file_names(robot.link_names)
        work = []
        results: list[Any] = []
        first_with_key: dict[str, int] = {}
        copies: list[tuple[int, int]] = []
        for index, mesh in enumerate(meshes):
            if mesh is None:
                continue
            reason = dec.flatness_reason(mesh.vertices, mesh.faces)
            if reason is not None:
                report.skipped.append(SkippedItem(robot.links[index].name, "convex_decomposition", reason))
                continue
            key = dec.mesh_key(mesh.vertices, mesh.faces, parameters)
            if key in first_with_key:  # the same mesh as an earlier link (left and right arms): decompose once
                copies.append((index, first_with_key[key]))
                continue
            first_with_key[key] = index
            cached = dec.load_cached(mesh.vertices, mesh.faces, parameters, cache_dir)
            if cached is not None:  # no worker process for what the cache already holds
                results.append((index, cached, True, None))
                continue
            work.append((index, mesh.vertices, mesh.faces, parameters, None if cache_dir is None else str(cache_dir)))
        results.extend(_run_jobs(work, jobs, progress, f"{report.name}: decomposition"))
        by_index = {int(result[0]): result for result in results}
        for index, original in copies:
            _, pieces, _, error = by_index[original]
            results.append((index, pieces, True, error))
        results.sort(key=lambda result: int(result[0]))
        for index, pieces, hit, error in results:
            link_name = robot.links[index].name
            if pieces is None:
                report.skipped.append(SkippedItem(link_name, "convex_decomposition", str(error)))
                continue
            report.cache_hits += int(hit)
            report.cache_misses += int(not hit)
            mesh = meshes[index]
            rgba = None if mesh is None else _mean_rgba(mesh)
            for piece_index, (piece_vertices, piece_faces) in enumerate(pieces):
                piece = _piece_mesh(piece_vertices, piece_faces, rgba)
                module_folder = folder / MESH_MODULE_FOLDERS["convex_decomposition"]
                for fmt, relative in _write_every_format(piece, module_folder, f"{stems[index]}/{piece_index}", root):
                    paths[fmt][index].append(relative)
            report.decomposition_links += 1
            report.decomposition_pieces += len(pieces)
    _write_module(
        folder,
        MESH_MODULE_FOLDERS["convex_decomposition"],
        {f"{fmt}_link_mesh_relative_paths": paths[fmt] for fmt in MESH_FORMATS},
        extra,
    )


def _worker_context() -> Any:
    """Workers forked from a clean fork server (started once, with numpy and vhacdx preloaded): cheap to start and,
    unlike a plain fork, safe next to bpy's or rclpy's threads. Spawn where there is no fork server (Windows)."""
    import multiprocessing

    if "forkserver" not in multiprocessing.get_all_start_methods():
        return get_context("spawn")
    context = get_context("forkserver")
    context.set_forkserver_preload(["numpy", "vhacdx", "apollo_blender_core.urdd.decompose"])
    return context


def _run_jobs(work: list[Any], jobs: int | None, progress: bool, desc: str) -> list[Any]:
    """Decompose in worker processes (see :func:`_worker_context`); in-process for one job."""
    if not work:
        return []
    workers = max(1, min(jobs or os.cpu_count() or 1, len(work)))
    bar = Progress(len(work), desc=desc, unit="link", enabled=progress)
    results: list[Any] = []
    try:
        if workers == 1:
            for job in work:
                results.append(dec.decompose_job(job))
                bar.update()
            return results
        # biggest meshes first, so the slowest link does not start last
        ordered = sorted(work, key=lambda job: -len(job[2]))
        broken: list[Any] = []
        with ProcessPoolExecutor(max_workers=workers, mp_context=_worker_context()) as pool:
            futures = [pool.submit(dec.decompose_job, job) for job in ordered]
            for future, job in zip(futures, ordered, strict=True):
                try:
                    results.append(future.result())
                    bar.update()
                except BrokenProcessPool:
                    broken.append(job)
        if broken and not results:
            # no worker ever worked: the environment cannot start them (a script read from stdin, an embedded
            # interpreter), not a mesh that crashes V-HACD; decompose here instead
            for job in broken:
                results.append(dec.decompose_job(job))
                bar.update()
        else:
            results.extend((job[0], None, False, "the decomposition worker crashed on this mesh") for job in broken)
    finally:
        bar.close()
    return results
