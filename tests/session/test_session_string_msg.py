"""std_msgs/String CDR and the robot name of a URDF: one implementation for the recorder, convert and the reader."""

from __future__ import annotations

import struct

import pytest
from rosbags.typesys import Stores, get_typestore

from apollo_blender_core.session.decode.string_msg import (
    decode_string_cdr,
    encode_string_cdr,
    is_description_topic,
    robot_name_of,
)

STORE = get_typestore(Stores.ROS2_HUMBLE)


@pytest.mark.parametrize("little_endian", [True, False])
def test_strings_round_trip_and_match_rosbags(little_endian: bool) -> None:
    text = '<robot name="ür5">\n</robot>'
    msg = STORE.types["std_msgs/msg/String"](data=text)
    theirs = bytes(STORE.serialize_cdr(msg, "std_msgs/msg/String", little_endian=little_endian))
    assert decode_string_cdr(theirs) == text
    ours = encode_string_cdr(text)
    assert STORE.deserialize_cdr(ours, "std_msgs/msg/String").data == text
    assert decode_string_cdr(ours) == text and decode_string_cdr(encode_string_cdr("")) == ""


def test_broken_strings_are_named() -> None:
    with pytest.raises(ValueError, match="at least 8 bytes, got 2"):
        decode_string_cdr(b"\x00\x01")
    with pytest.raises(ValueError, match="claims 100 bytes but holds 3"):
        decode_string_cdr(b"\x00\x01\x00\x00" + struct.pack("<I", 100) + b"abc")


def test_robot_name_of_reads_the_robot_element_only() -> None:
    assert robot_name_of('<?xml version="1.0"?>\n<robot name="ur5">') == "ur5"
    assert robot_name_of("<robot\n  xmlns:xacro='x'  name = 'pr2' >") == "pr2"
    assert robot_name_of('<robot name="it\'s">') == "it's"
    assert robot_name_of('<robot_description name="no"/><robot>') is None
    assert robot_name_of("<urdf/>") is None and robot_name_of("") is None


def test_description_topics() -> None:
    assert is_description_topic("/robot_description", "std_msgs/msg/String")
    assert is_description_topic("/arm/robot_description/", "std_msgs/msg/String")
    assert not is_description_topic("/robot_description", "std_msgs/msg/Int32")
    assert not is_description_topic("/robot_description_semantic_x", "std_msgs/msg/String")
