"""What text the store accepts: rules shared by the API's request bodies and the archive's
manifest, so that whatever one takes in the other can carry back out."""

from __future__ import annotations

import re

_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")
_CONTROL_BUT_WHITESPACE = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f]")
"""Control characters but tab and line breaks. PostgreSQL cannot store NUL at all."""


def no_control_characters(value: str) -> str:
    """A name: one line of printable text (an archive could not carry it back otherwise)."""
    match = _CONTROL.search(value)
    if match:
        raise ValueError(f"must not contain control characters (found {match.group()!r} at {match.start()})")
    return value


def no_control_characters_but_whitespace(value: str) -> str:
    """A text: line breaks and tabs, but no other control characters."""
    match = _CONTROL_BUT_WHITESPACE.search(value)
    if match:
        raise ValueError(f"must not contain control characters other than tab and line breaks "
                         f"(found {match.group()!r} at {match.start()})")
    return value
