"""Fuzzed display topics (hypothesis, see :mod:`support.display_fuzz`) are planned without an exception: every
message is shown or reported, and nothing planned (geometry, framing points, the ground) is non-finite, with the
default display options or some of their choices."""

from __future__ import annotations

from hypothesis import strategies as st
from support.display_fuzz import (
    corpus_topics,
    display_options,
    each_corpus_case,
    fuzz_each_type,
    fuzzed_topic,
    plan_topics,
    topics_for,
)


@fuzz_each_type(40)
def test_fuzzed_topics_plan_to_finite_geometry_or_are_reported(msgtype: str, data: st.DataObject) -> None:
    plan_topics(topics_for(msgtype, data.draw(fuzzed_topic(msgtype))), data.draw(display_options()))


@each_corpus_case
def test_corpus_messages_plan_to_finite_geometry_or_are_reported(msgtype: str, cdr: bytes) -> None:
    plan_topics(corpus_topics(msgtype, cdr))
