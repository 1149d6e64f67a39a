"""Loading URDFs: the shared real robots, xacro, mesh URI resolution, materials, and every bad-input case."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_data

from apollo_blender_core.errors import OptionError, URDFError
from apollo_blender_core.model.loading import load_urdf_robot
from apollo_blender_core.model.urdf import parse_package_paths, resolve_mesh_uri

SHARED_ROBOTS = {
    # name: (folder, file, links, joints, dofs, mimic joints)
    "ur5": ("ur_description", "ur5.urdf", 11, 10, 6, 0),
    "fanuc": ("moveit_resources_fanuc_description", "fanuc.urdf", 9, 8, 6, 0),
    "panda": ("moveit_resources_panda_description", "panda.urdf", 12, 11, 8, 1),
    "robotiq_2f_85": ("robotiq_2f_85_gripper_visualization", "robotiq_arg2f_85_model.urdf", 11, 10, 1, 5),
    "robotiq_2f_140": ("robotiq_2f_140_gripper_visualization", "robotiq_arg2f_140_model.urdf", 11, 10, 1, 5),
    "turtlebot3_burger": ("turtlebot3_description", "turtlebot3_burger.urdf", 7, 6, 2, 0),
    "pr2": ("moveit_resources_pr2_description", "robot.xml", 95, 94, 39, 6),
}


def shared_urdf(name: str) -> Path:
    folder, file, *_ = SHARED_ROBOTS[name]
    return shared_data("urdf", name, folder, "urdf", file)


def tiny_urdf(body: str, name: str = "tiny") -> str:
    return f'<?xml version="1.0"?>\n<robot name="{name}">\n{body}\n</robot>\n'


TWO_LINKS = """
<link name="base"/>
<link name="arm"/>
<joint name="j1" type="revolute">
  <parent link="base"/><child link="arm"/>
  <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
  <limit lower="-1" upper="1" effort="1" velocity="1"/>
</joint>
"""


@pytest.mark.parametrize("name", sorted(SHARED_ROBOTS))
def test_every_shared_robot_loads_with_all_meshes(name: str) -> None:
    _, _, n_links, n_joints, n_dofs, n_mimic = SHARED_ROBOTS[name]
    robot = load_urdf_robot(shared_urdf(name))
    assert (len(robot.links), len(robot.joints), robot.num_dofs) == (n_links, n_joints, n_dofs)
    assert sum(joint.mimic is not None for joint in robot.joints) == n_mimic
    assert robot.missing_meshes == ()
    meshes = [v.geometry for link in robot.links for v in (*link.visuals, *link.collisions)
              if v.geometry.kind == "mesh"]
    assert meshes and all(g.path is not None and g.path.is_file() for g in meshes)
    assert robot.lower.shape == robot.upper.shape == (n_dofs,)
    assert np.all(robot.lower <= robot.upper)


def test_pr2_old_style_transmissions_and_gazebo_are_dropped_with_a_warning() -> None:
    robot = load_urdf_robot(shared_urdf("pr2"))
    assert any("30 <transmission>" in w for w in robot.warnings)
    assert any("<gazebo>" in w for w in robot.warnings)
    assert "<transmission" not in robot.urdf_xml
    assert robot.root_link == "base_footprint"


def test_mesh_scale_and_package_uri_are_kept() -> None:
    robot = load_urdf_robot(shared_urdf("robotiq_2f_85"))
    geometry = robot.link("robotiq_arg2f_base_link").visuals[0].geometry
    assert geometry.kind == "mesh"
    assert geometry.uri is not None and geometry.uri.startswith("package://robotiq_2f_85_gripper_visualization/")
    np.testing.assert_allclose(geometry.scale, [0.001, 0.001, 0.001])
    assert geometry.path is not None and geometry.path.suffix == ".dae"


def test_inline_and_named_material_colors() -> None:
    visual = load_urdf_robot(shared_urdf("ur5")).link("base_link_inertia").visuals[0]
    assert visual.material_name == "LightGrey"
    np.testing.assert_allclose(visual.rgba, [0.7, 0.7, 0.7, 1.0])
    # the PR2 names robot-level materials: <material name="Grey2"/> -> <color rgba="0.9 0.9 0.9 1.0"/>
    visual = load_urdf_robot(shared_urdf("pr2")).link("torso_lift_link").visuals[0]
    assert visual.material_name == "Grey2"
    np.testing.assert_allclose(visual.rgba, [0.9, 0.9, 0.9, 1.0])


def test_named_material_defined_at_robot_level_in_text(tmp_path: Path) -> None:
    text = tiny_urdf("""
<material name="orange"><color rgba="1 0.5 0 1"/></material>
<link name="base"><visual><geometry><box size="1 2 3"/></geometry><material name="orange"/></visual>
<visual><geometry><sphere radius="0.5"/></geometry><material name="nowhere"/></visual></link>""")
    robot = load_urdf_robot(text)
    first, second = robot.link("base").visuals
    np.testing.assert_allclose(first.rgba, [1, 0.5, 0, 1])
    np.testing.assert_allclose(first.geometry.size, [1, 2, 3])
    assert second.rgba is None and second.geometry.kind == "sphere" and second.geometry.radius == 0.5
    assert any("'nowhere'" in w and "not defined" in w for w in robot.warnings)


def test_capsule_geometry_is_kept_as_capsule() -> None:
    robot = load_urdf_robot(tiny_urdf(
        '<link name="base"><collision><geometry><capsule radius="0.1" length="0.4"/></geometry></collision>'
        '<collision><geometry><cylinder radius="0.2" length="0.3"/></geometry></collision></link>'))
    capsule, cylinder = robot.link("base").collisions
    assert (capsule.geometry.kind, capsule.geometry.radius, capsule.geometry.length) == ("capsule", 0.1, 0.4)
    assert cylinder.geometry.kind == "cylinder"
    assert robot.urdf_xml.count("<capsule") == 1 and "apollo_capsule" not in robot.urdf_xml
    again = load_urdf_robot(robot.urdf_xml)  # the sanitised text round-trips
    assert [c.geometry.kind for c in again.link("base").collisions] == ["capsule", "cylinder"]


def test_undeclared_namespace_prefix_is_dropped_with_a_warning() -> None:
    text = tiny_urdf(TWO_LINKS.replace('<link name="arm"/>', '<link name="arm" drake:foo="1"><drake:thing/></link>')
                     + '<drake:collision_filter_group name="g"/>')
    robot = load_urdf_robot(text)
    assert robot.link_names == ("base", "arm")
    assert any("drake" in w and "xmlns" in w for w in robot.warnings)
    assert "drake" not in robot.urdf_xml


def test_xacro_is_expanded_with_package_paths(tmp_path: Path) -> None:
    pkg = tmp_path / "src" / "my_pkg"
    (pkg / "meshes").mkdir(parents=True)
    (pkg / "meshes" / "m.stl").write_bytes(b"solid x\nendsolid x\n")
    (pkg / "inc.xacro").write_text(
        '<robot xmlns:xacro="http://www.ros.org/wiki/xacro">'
        '<xacro:macro name="arm" params="n"><link name="${n}"/></xacro:macro></robot>')
    main = tmp_path / "robot.urdf.xacro"
    main.write_text(
        '<robot name="xbot" xmlns:xacro="http://www.ros.org/wiki/xacro">'
        '<xacro:include filename="$(find my_pkg)/inc.xacro"/>'
        '<xacro:property name="len" value="0.25"/>'
        '<link name="base"><visual><geometry><mesh filename="package://my_pkg/meshes/m.stl"/></geometry></visual>'
        '</link><xacro:arm n="tip"/>'
        '<joint name="j" type="prismatic"><parent link="base"/><child link="tip"/>'
        '<origin xyz="0 0 ${len}"/><axis xyz="1 0 0"/><limit lower="0" upper="${2*len}" effort="1" velocity="1"/>'
        '</joint></robot>')
    robot = load_urdf_robot(main, package_paths={"my_pkg": pkg})
    assert robot.name == "xbot" and robot.link_names == ("base", "tip")
    assert robot.upper[0] == pytest.approx(0.5)
    assert robot.link("base").visuals[0].geometry.path == (pkg / "meshes" / "m.stl").resolve()
    with pytest.raises(URDFError, match=r"\$\(find my_pkg\).*package_paths"):
        load_urdf_robot(main, package_paths={"other": tmp_path})


def test_resolve_mesh_uri_search_order(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def make(root: Path, pkg: str) -> Path:
        mesh = root / pkg / "meshes" / "a.stl"
        mesh.parent.mkdir(parents=True, exist_ok=True)
        mesh.write_text("solid\nendsolid\n")
        return mesh.resolve()

    explicit = make(tmp_path / "explicit", "p")
    ament = make(tmp_path / "ament" / "share", "p")
    ros = make(tmp_path / "ros", "p")
    upward = make(tmp_path / "ws", "p")
    base_dir = tmp_path / "ws" / "robot" / "urdf"
    base_dir.mkdir(parents=True)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "ament"))
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ros"))
    uri = "package://p/meshes/a.stl"
    assert resolve_mesh_uri(uri, package_paths={"p": explicit.parents[1]}, base_dir=base_dir) == explicit
    assert resolve_mesh_uri(uri, base_dir=base_dir) == ament
    assert resolve_mesh_uri("package:///p/meshes/a.stl", base_dir=base_dir) == ament
    monkeypatch.delenv("AMENT_PREFIX_PATH")
    assert resolve_mesh_uri(uri, base_dir=base_dir) == ros
    nested = make(tmp_path / "ws1" / "src" / "repo", "q")
    (nested.parents[1] / "package.xml").write_text("<package/>")
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ws1"))
    assert resolve_mesh_uri("package://q/meshes/a.stl") == nested
    monkeypatch.delenv("ROS_PACKAGE_PATH")
    assert resolve_mesh_uri(uri, base_dir=base_dir) == upward
    assert resolve_mesh_uri(uri) is None
    assert resolve_mesh_uri("package://p/meshes/missing.stl", base_dir=base_dir) is None
    assert resolve_mesh_uri(f"file://{upward}") == upward
    assert resolve_mesh_uri(str(upward)) == upward
    assert resolve_mesh_uri("../../p/meshes/a.stl", base_dir=base_dir) == upward
    assert resolve_mesh_uri("http://example.com/a.stl", base_dir=base_dir) is None


def test_parse_package_paths(tmp_path: Path) -> None:
    assert parse_package_paths([f"a={tmp_path}", f" b = {tmp_path} "]) == {"a": tmp_path, "b": tmp_path}
    with pytest.raises(OptionError, match="PKG=DIR"):
        parse_package_paths(["no_equals_sign"])
    with pytest.raises(OptionError, match="does not exist"):
        parse_package_paths([f"a={tmp_path / 'nope'}"])


def test_a_directory_is_refused(tmp_path: Path) -> None:
    with pytest.raises(URDFError, match=r"is a directory; pass a \.urdf/\.xacro file"):
        load_urdf_robot(tmp_path)


def test_missing_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(URDFError, match="does not exist"):
        load_urdf_robot(tmp_path / "nope.urdf")


# -- bad input: one case per kind of mistake ------------------------------------------------------------------------


def test_not_xml() -> None:
    with pytest.raises(URDFError, match="not well-formed XML"):
        load_urdf_robot("<robot name='x'><link name='a'></robot")


def test_not_xml_file(tmp_path: Path) -> None:
    path = tmp_path / "robot.urdf"
    path.write_text("this is not xml")
    with pytest.raises(URDFError, match="not well-formed XML"):
        load_urdf_robot(path)


def test_external_entity_is_refused(tmp_path: Path) -> None:
    secret = tmp_path / "secret.txt"
    secret.write_text("top secret")
    text = (f'<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY xxe SYSTEM "file://{secret}">]>'
            '<robot name="&xxe;"><link name="a"/></robot>')
    with pytest.raises(URDFError, match=r"declares XML entities.*remove"):
        load_urdf_robot(text)


def test_billion_laughs_is_refused() -> None:
    entities = '<!ENTITY lol "lol">' + "".join(
        f'<!ENTITY lol{i} "{("&lol" + str(i - 1) + ";") * 10 if i > 1 else "&lol;" * 10}">' for i in range(1, 10))
    text = f'<?xml version="1.0"?><!DOCTYPE lolz [{entities}]><robot name="&lol9;"><link name="a"/></robot>'
    with pytest.raises(URDFError, match="billion-laughs"):
        load_urdf_robot(text)


def test_oversized_text_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    import apollo_blender_core.model.urdf as urdf_module

    monkeypatch.setattr(urdf_module, "MAX_URDF_BYTES", 100)
    with pytest.raises(URDFError, match="limit"):
        load_urdf_robot(tiny_urdf(TWO_LINKS))


def test_joint_naming_a_missing_link() -> None:
    text = tiny_urdf(TWO_LINKS.replace('<child link="arm"/>', '<child link="forearm"/>'))
    with pytest.raises(URDFError, match=r"joint 'j1' names child link 'forearm', which is not defined.*<link"):
        load_urdf_robot(text)


def test_two_roots() -> None:
    with pytest.raises(URDFError, match=r"2 root links \(base, other\).*fixed joints"):
        load_urdf_robot(tiny_urdf(TWO_LINKS + '<link name="other"/>'))


def test_cycle() -> None:
    body = TWO_LINKS + """
<link name="c"/>
<joint name="j2" type="fixed"><parent link="arm"/><child link="c"/></joint>
<joint name="j3" type="fixed"><parent link="c"/><child link="base"/></joint>"""
    with pytest.raises(URDFError, match=r"joints j1, j2, j3 form a cycle.*remove one joint"):
        load_urdf_robot(tiny_urdf(body))


def test_link_with_two_parents() -> None:
    body = TWO_LINKS + '<link name="c"/><joint name="j2" type="fixed"><parent link="c"/><child link="arm"/></joint>'
    with pytest.raises(URDFError, match=r"link 'arm' is the child of two joints \('j1' and 'j2'\)"):
        load_urdf_robot(tiny_urdf(body))


def test_unknown_joint_type() -> None:
    with pytest.raises(URDFError, match=r"joint 'j1' has unknown type 'hinge'; use one of .*revolute"):
        load_urdf_robot(tiny_urdf(TWO_LINKS.replace('type="revolute"', 'type="hinge"')))


def test_zero_length_axis() -> None:
    with pytest.raises(URDFError, match=r"joint 'j1' has a zero-length <axis.*non-zero"):
        load_urdf_robot(tiny_urdf(TWO_LINKS.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>')))


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_non_finite_origin(bad: str) -> None:
    text = tiny_urdf(TWO_LINKS.replace('xyz="0 0 0.1"', f'xyz="0 {bad} 0.1"'))
    with pytest.raises(URDFError, match=r"joint 'j1' <origin xyz> contains NaN or inf.*finite"):
        load_urdf_robot(text)


def test_non_finite_visual_origin() -> None:
    text = tiny_urdf('<link name="a"><visual><origin rpy="nan 0 0"/><geometry><sphere radius="1"/></geometry>'
                     '</visual></link>')
    with pytest.raises(URDFError, match=r"link 'a' visual 0 <origin rpy> contains NaN"):
        load_urdf_robot(text)


def test_missing_mesh_is_a_warning_not_an_error(tmp_path: Path) -> None:
    path = tmp_path / "robot.urdf"
    path.write_text(tiny_urdf(
        '<link name="a"><visual><geometry><mesh filename="package://nopkg/meshes/gone.dae"/></geometry></visual>'
        '<collision><geometry><mesh filename="meshes/gone.stl"/></geometry></collision></link>'))
    robot = load_urdf_robot(path)
    assert robot.missing_meshes == ("package://nopkg/meshes/gone.dae", "meshes/gone.stl")
    assert robot.link("a").visuals[0].geometry.path is None
    assert any("'package://nopkg/meshes/gone.dae'" in w and "--package-path" in w for w in robot.warnings)


def test_empty_robot() -> None:
    with pytest.raises(URDFError, match=r"robot 'tiny' has no <link>"):
        load_urdf_robot(tiny_urdf(""))


def test_empty_text() -> None:
    for text in ("", "   \n"):
        with pytest.raises(URDFError, match="empty"):
            load_urdf_robot(text)


def test_root_is_not_robot() -> None:
    with pytest.raises(URDFError, match=r"root element is <sdf>, expected <robot>"):
        load_urdf_robot('<sdf version="1.6"><model name="m"/></sdf>')


def test_mimic_of_a_missing_joint() -> None:
    body = TWO_LINKS + ('<link name="c"/><joint name="j2" type="revolute"><parent link="arm"/><child link="c"/>'
                        '<limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="ghost"/></joint>')
    with pytest.raises(URDFError, match=r"joint 'j2' mimics joint 'ghost', which is not defined"):
        load_urdf_robot(tiny_urdf(body))


def test_mimic_cycle() -> None:
    body = """<link name="a"/><link name="b"/><link name="c"/>
<joint name="j1" type="continuous"><parent link="a"/><child link="b"/><mimic joint="j2"/></joint>
<joint name="j2" type="continuous"><parent link="b"/><child link="c"/><mimic joint="j1"/></joint>"""
    with pytest.raises(URDFError, match=r"mimic joints form a cycle \(j1 -> j2 -> j1\)"):
        load_urdf_robot(tiny_urdf(body))


def test_duplicate_link_name() -> None:
    with pytest.raises(URDFError, match=r"link 'base' is defined twice"):
        load_urdf_robot(tiny_urdf(TWO_LINKS + '<link name="base"/>'))


def test_revolute_without_limit_warns_and_is_unlimited() -> None:
    robot = load_urdf_robot(tiny_urdf(TWO_LINKS.replace(
        '<limit lower="-1" upper="1" effort="1" velocity="1"/>', "")))
    assert robot.lower[0] == -math.inf and robot.upper[0] == math.inf
    assert any("'j1' (revolute) has no <limit>" in w for w in robot.warnings)


def test_xacro_args(tmp_path: Path) -> None:
    path = tmp_path / "arm.xacro"
    path.write_text(
        '<robot name="arm" xmlns:xacro="http://www.ros.org/wiki/xacro">'
        '<xacro:arg name="prefix" default="left_"/><xacro:arg name="reach" default="1.0"/>'
        '<link name="$(arg prefix)base"/><link name="$(arg prefix)tip"/>'
        '<joint name="$(arg prefix)j" type="prismatic"><parent link="$(arg prefix)base"/>'
        '<child link="$(arg prefix)tip"/><limit lower="0" upper="$(arg reach)" effort="1" velocity="1"/></joint>'
        "</robot>")
    assert load_urdf_robot(path).link_names == ("left_base", "left_tip")
    robot = load_urdf_robot(path, xacro_args={"prefix": "right_", "reach": "0.3"})
    assert robot.link_names == ("right_base", "right_tip") and robot.upper[0] == pytest.approx(0.3)


def test_declared_namespaces_and_a_default_namespace() -> None:
    text = ('<robot xmlns="http://drake.mit.edu" xmlns:drake="http://drake.mit.edu/ext" name="d">'
            + TWO_LINKS.replace("</joint>", "<drake:acceleration>3</drake:acceleration></joint>") + "</robot>")
    robot = load_urdf_robot(text)
    assert robot.link_names == ("base", "arm") and robot.dof_names == ("j1",)
    assert any("default XML namespace 'http://drake.mit.edu'" in w for w in robot.warnings)
    assert any("dropped 1 <drake:acceleration>" in w for w in robot.warnings)


def test_xacro_content_under_a_urdf_name_is_expanded(tmp_path: Path) -> None:
    path = tmp_path / "robot.urdf"
    path.write_text('<robot name="x" xmlns:xacro="http://www.ros.org/wiki/xacro"><xacro:property name="n" value="b"/>'
                    '<link name="${n}ase"/></robot>')
    assert load_urdf_robot(path).link_names == ("base",)


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ('<joint name="j" type="fixed"><child link="b"/></joint>',
         r"joint\[@name='j'\]: Required element not set in XML: parent"),
        ('<joint name="j" type="fixed"><parent link="a"/><child link="b"/><origin xyz="1 x 0"/></joint>',
         r"joint\[@name='j'\]/origin\[@xyz\]: could not convert string to float"),
        ('<joint name="j"><parent link="a"/><child link="b"/></joint>', r"joint 'j' has no type attribute"),
    ],
)
def test_malformed_elements_are_named(body: str, message: str) -> None:
    with pytest.raises(URDFError, match=message):
        load_urdf_robot(tiny_urdf('<link name="a"/><link name="b"/>' + body))


def test_an_external_dtd_is_not_fetched(tmp_path: Path) -> None:
    dtd = tmp_path / "evil.dtd"
    dtd.write_text('<!ATTLIST robot name CDATA "from-the-dtd">')
    robot = load_urdf_robot(
        f'<?xml version="1.0"?><!DOCTYPE robot SYSTEM "file://{dtd}"><robot><link name="a"/></robot>'
    )
    assert robot.name == "robot"  # the DTD's default name was not applied
    assert any("no name attribute" in w for w in robot.warnings)
