"""Exception types raised at the library's API edge.

Every exception a user can cause by bad input derives from `RelnavError`, so
the command line can turn it into one line naming the bad file, key or value.
`one_line` makes such a line out of a third-party library's message.
"""

import re

__all__ = ["RelnavError", "ConfigError", "InputError", "one_line"]

# A Rust source location Zenoh appends to its errors: " at /root/.cargo/.../lib.rs:62."
_RUST_SOURCE = re.compile(r"\s+at\s+\S+\.rs:\d+\.?")


class RelnavError(Exception):
    """Base of all errors caused by bad input (never by a bug)."""


class ConfigError(RelnavError, ValueError):
    """A configuration file or argument is invalid; the message names file and key."""


class InputError(RelnavError, ValueError):
    """A measurement or argument passed to a library function is invalid."""


def one_line(text: str) -> str:
    """``text`` without Rust source locations, its whitespace runs (newlines too) one space."""
    return " ".join(_RUST_SOURCE.sub("", text).split())
