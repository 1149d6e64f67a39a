"""Bag sources: the containers a session can come from (rosbag2 folders, bare MCAP, ROS 1 bags).

Each source yields raw records (topic, type, log time, CDR bytes); decoding lives in :mod:`..decode`.
"""
