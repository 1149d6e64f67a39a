"""The robot model (pure): rotations and transforms, URDF/xacro parsing, the ``Robot``, kinematics and meshes.

``transforms`` (rotations, rigid transforms), ``urdf`` (reading and sanitising URDF/xacro text), ``elements`` (the
frozen link, joint and geometry dataclasses), ``robot`` (:class:`~apollo_blender_core.model.robot.Robot`),
``loading`` (URDF -> ``Robot``), ``kinematics`` (FK, Jacobians), ``ik``, ``meshes`` (``MeshData`` and its
operations), ``mesh_files`` (``load_mesh``), ``link_meshes`` (meshes of URDF geometry and links).

The lowest layer: nothing here knows URDDs, sessions, plans or Blender.
"""
