"""Identifier rules shared by every file: trainers split "<scan>_<vp>" on the underscore."""
from __future__ import annotations

import re

# A plain name: letters, digits, dashes; no underscore, no path separators, no dots.
_PLAIN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9-]*$")


def is_plain_id(value: str) -> bool:
    return bool(_PLAIN.match(value))


def check_plain_id(value: str, what: str) -> str:
    if not isinstance(value, str) or not is_plain_id(value):
        raise ValueError(
            f"{what} {value!r} is not a plain name (letters, digits and '-', no '_')"
        )
    return value
