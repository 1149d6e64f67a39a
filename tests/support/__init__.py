"""Helpers shared by the tests: small robots, bag and session builders, ROS messages, the source import graph."""
