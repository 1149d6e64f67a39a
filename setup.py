"""apollo_blender: one tree that builds as a ROS 2 ament_python package and installs with pip.

`pip install .` installs the pure core only; `[ros]` adds the ROS 2 Kilted wheels from PyPI and `[blender]`
the bpy wheel. Under colcon, rclpy and the messages come from the distro instead.
"""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "apollo_blender"

setup(
    name=PACKAGE,
    version="0.1.0",
    description="Turn what a ROS 2 robot did into publication-quality Blender scenes, figures and videos.",
    long_description=open("README.md", encoding="utf-8").read(),
    long_description_content_type="text/markdown",
    license="MIT",
    python_requires=">=3.10",
    packages=find_packages(include=["apollo_blender_core", "apollo_blender_core.*", "apollo_blender_ros",
                                    "apollo_blender_ros.*"]),
    package_data={"apollo_blender_core": ["py.typed", "data/*", "data/**/*"], "apollo_blender_ros": ["*.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    install_requires=[
        "numpy>=1.23",
        "urdf-parser-py>=0.0.4",
        "xacro>=2.0",
        "lxml>=4.9",
        "trimesh>=4.0",
        "pycollada>=0.8",
        "rosbags>=0.10",
        "mcap>=1.1",
        "tqdm>=4.60",
        "scipy>=1.9",
        "packaging>=22",  # `addon build` reads requirement markers
    ],
    extras_require={
        "ros": [line for line in open("requirements/ros.txt") if line.strip() and not line.startswith("#")],
        "blender": ["bpy>=4.2"],
        "decompose": ["vhacdx>=0.1"],
        "fast": ["zlib-ng>=1.0"],  # MCAP chunk CRCs checked several times faster
        # replay --legend's colour bars and the figure's page (PNG); also decodes CompressedImage topics
        "figures": ["pillow>=10.1", "reportlab>=5.2"],  # reportlab: the figure's PDF
        "render": ["dask[distributed]>=2024.1", "imageio-ffmpeg>=0.5"],
    },
    zip_safe=False,
    entry_points={
        "console_scripts": [
            "apollo-blender = apollo_blender_core.cli:main",
            "apollo-blender-record = apollo_blender_ros.recorder:main",
            # ROS 2 executables (`ros2 run apollo_blender <name>`), installed to lib/apollo_blender by setup.cfg.
            "recorder = apollo_blender_ros.recorder:main",
            "demo_publisher = apollo_blender_ros.demo.publisher:main",
        ],
        # Subcommands of `apollo-blender` that live outside the core (see apollo_blender_core/cli/__init__.py).
        "apollo_blender.commands": [
            "demo = apollo_blender_ros.demo.command:register",
            "live = apollo_blender_ros.live.command:register",
        ],
        # The live engine the Blender add-on's ROS 2 panel steps (found by this group: the core never names it).
        "apollo_blender.live": [
            "engine = apollo_blender_ros.live.engine",
        ],
    },
)
