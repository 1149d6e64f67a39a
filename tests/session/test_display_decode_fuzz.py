"""Fuzzed display messages (hypothesis: random field values, truncations, bit flips, see
:mod:`support.display_fuzz`) decode or are skipped: a decoder returns its message or raises
MalformedMessageError (the display rule's NotShownError among them), and the reader reports every message it
skipped; never another exception."""

from __future__ import annotations

from hypothesis import strategies as st
from support.display_fuzz import Topic, decode_topics, each_corpus_case, fuzz_each_type, fuzzed_cdr

from apollo_blender_core.session.decode.cdr_cursor import MalformedMessageError
from apollo_blender_core.session.decode.display_decoders import decode_display, decode_shown


def decodes_or_is_malformed(msgtype: str, data: bytes) -> None:
    for decode in (decode_display, decode_shown):
        try:
            decode(msgtype, data)
        except MalformedMessageError as error:  # NotShownError included: the display rule's skip
            assert str(error)
    for first_only in (False, True):  # as replay and as info read a topic
        decode_topics([Topic("/fuzzed", msgtype, [(0, data)])], first_only=first_only)


@fuzz_each_type(60)
def test_fuzzed_messages_decode_or_are_skipped_with_a_reason(msgtype: str, data: st.DataObject) -> None:
    decodes_or_is_malformed(msgtype, data.draw(fuzzed_cdr(msgtype)))


@each_corpus_case
def test_corpus_messages_decode_or_are_skipped_with_a_reason(msgtype: str, cdr: bytes) -> None:
    decodes_or_is_malformed(msgtype, cdr)
