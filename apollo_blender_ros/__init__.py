"""ROS 2 side of apollo_blender: the recorder node and the demo publisher (rclpy).

Importing this package does not import rclpy; only the node modules do.
"""
