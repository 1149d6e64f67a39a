"""Vectorised decoders of the message types a session holds (JointState, TF, MarkerArray, String).

Each works on raw CDR bytes with numpy, independent of where the bytes came from.
"""
