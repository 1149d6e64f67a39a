"""Run inside the apollo-toolbox-py venv: load a URDD with the original toolbox and print its FK as JSON.

Usage: python apollo_toolbox_fk.py ROOT NAME STATES_JSON

STATES_JSON is a JSON list of states (lists of floats). Prints one JSON object: ``num_dofs``, ``link_names``,
``poses`` (per state, per link, a 4x4 list) and ``mesh_files`` (how many of the files each mesh module lists
exist, resolved through the toolbox's own path recovery, as its Blender loader does).
"""

from __future__ import annotations

import json
import sys


def main(argv: list[str]) -> int:
    root_text, name, states_json = argv
    from apollo_toolbox_py.apollo_py.apollo_py_robotics.resources_directories import ResourcesRootDirectory
    from apollo_toolbox_py.apollo_py.path_buf import PathBuf
    from apollo_toolbox_py.apollo_py_numpy.apollo_py_numpy_linalg.vectors import V

    root = ResourcesRootDirectory(PathBuf(root_text))
    chain = root.get_subdirectory(name).to_chain_numpy()
    poses = []
    for state in json.loads(states_json):
        per_link = []
        for frame in chain.fk(V(state)):
            rotation = frame.rotation.to_rotation_matrix().array.tolist()
            translation = frame.translation.array.tolist()
            per_link.append([[*rotation[i], translation[i]] for i in range(3)] + [[0.0, 0.0, 0.0, 1.0]])
        poses.append(per_link)

    def existing(paths: list) -> int:
        flat = [p for entry in paths for p in (entry if isinstance(entry, list) else [entry])]
        return sum(1 for p in flat if p is not None and p.exists())

    mesh_files = {
        "plain_glb": existing(chain.plain_meshes_module.recover_full_glb_path_bufs(root)),
        "plain_obj": existing(chain.plain_meshes_module.recover_full_obj_path_bufs(root)),
        "convex_hull_obj": existing(chain.convex_hull_meshes_module.recover_full_obj_path_bufs(root)),
        "convex_decomposition_obj": existing(chain.convex_decomposition_meshes_module.recover_full_obj_path_bufs(root)),
        "original": existing(chain.original_meshes_module.recover_full_path_bufs(root)),
    }
    json.dump(
        {
            "num_dofs": chain.dof_module.num_dofs,
            "link_names": [link.name for link in chain.urdf_module.links],
            "poses": poses,
            "mesh_files": mesh_files,
        },
        sys.stdout,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
