"""The error family. Every message says what was wrong, with the offending value, and how to fix it."""

from __future__ import annotations


class ApolloBlenderError(Exception):
    """Base of every error apollo_blender raises for bad input. The CLI prints these as ``error: ...``."""


class URDFError(ApolloBlenderError):
    """A URDF (or xacro, or URDD) that cannot be turned into a robot model."""


class GeometryError(ApolloBlenderError, ValueError):
    """Arrays of the wrong shape or with unusable values given to the geometry maths (rotations, transforms,
    primitive poses). Also a ``ValueError``, as numpy's own argument errors are."""


class KinematicsError(ApolloBlenderError):
    """Bad arguments to forward/inverse kinematics (wrong shape, unknown link)."""


class URDDError(ApolloBlenderError):
    """A Universal Robot Description Directory that cannot be read or written."""


class MeshError(ApolloBlenderError):
    """A mesh file that cannot be read."""


class SessionError(ApolloBlenderError):
    """A session file or rosbag that cannot be read or written."""


class ReplayError(ApolloBlenderError):
    """Input that cannot be replayed into a scene."""


class RenderError(ApolloBlenderError):
    """A render that cannot run (missing engine, EGL, bad settings)."""


class FigureError(ApolloBlenderError):
    """A figure that cannot be planned or laid out (no panels, unknown instants or views, a page it cannot fill)."""


class OptionError(ApolloBlenderError):
    """A value of an option (command line, add-on field or ROS parameter) that cannot be read; the message names
    the value and the form it must take."""


class OutputPathError(OptionError):
    """An output path that cannot be written (found before any work starts)."""
