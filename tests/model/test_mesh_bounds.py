"""Mesh file bounds read from headers (GLB accessors, binary STL records) against the loaded mesh."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from apollo_blender_core.model.mesh_bounds import mesh_file_bounds


def test_mesh_bounds_from_file_headers_equal_the_loaded_mesh(tmp_path: Path) -> None:
    import trimesh

    from apollo_blender_core.model.mesh_files import load_mesh
    from apollo_blender_core.urdd.glb import write_mesh

    box = trimesh.creation.box(extents=(0.2, 0.4, 0.6))
    box.apply_translation((1.0, -2.0, 0.5))
    stl, ascii_stl, glb = tmp_path / "part.stl", tmp_path / "ascii.stl", tmp_path / "part.glb"
    box.export(stl)
    ascii_stl.write_text(trimesh.exchange.stl.export_stl_ascii(box))
    write_mesh(load_mesh(stl), glb)
    expected = [[0.9, -2.2, 0.2], [1.1, -1.8, 0.8]]
    for path in (stl, ascii_stl, glb):
        np.testing.assert_allclose(mesh_file_bounds(path), expected, atol=1e-6, err_msg=path.name)
        np.testing.assert_allclose(mesh_file_bounds(path), load_mesh(path).bounds(), atol=1e-6)
    assert mesh_file_bounds(tmp_path / "missing.stl") is None
    (tmp_path / "broken.glb").write_bytes(b"glTF\x02\x00\x00\x00")
    assert mesh_file_bounds(tmp_path / "broken.glb") is None
