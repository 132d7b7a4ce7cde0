"""Validation helpers shared by the radio configuration dataclasses.

Every check raises `swarm_relnav.errors.ConfigError` with a message that names the
dataclass and field (``RangingConfig.sigma_m: must be >= 0, got -1.0``), so the command
line can print it as one line. TOML tables are read into these dataclasses by
`swarm_relnav.config.read_config`, which puts the file and key in front.
"""

from __future__ import annotations

import math

from swarm_relnav.errors import ConfigError


def field_error(owner: object, name: str, message: str) -> ConfigError:
    """A ConfigError naming ``Owner.name``."""
    return ConfigError(f"{type(owner).__name__}.{name}: {message}")


def check_number(owner: object, name: str, *, lo: float | None = None, hi: float | None = None,
                 lo_open: bool = False, allow_inf: bool = False) -> float:
    """Check that ``owner.name`` is a real number in the given interval; return it as float."""
    x = getattr(owner, name)
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise field_error(owner, name, f"expected a number, got {type(x).__name__}")
    x = float(x)
    if math.isnan(x) or (math.isinf(x) and not allow_inf):
        raise field_error(owner, name, f"must be finite, got {x}")
    if lo is not None and (x < lo or (lo_open and x == lo)):
        raise field_error(owner, name, f"must be {'>' if lo_open else '>='} {lo}, got {x}")
    if hi is not None and x > hi:
        raise field_error(owner, name, f"must be <= {hi}, got {x}")
    return x


def check_int(owner: object, name: str, *, lo: int) -> int:
    """Check that ``owner.name`` is an int >= ``lo``."""
    x = getattr(owner, name)
    if isinstance(x, bool) or not isinstance(x, int):
        raise field_error(owner, name, f"expected an int, got {type(x).__name__}")
    if x < lo:
        raise field_error(owner, name, f"must be >= {lo}, got {x}")
    return x


def check_choice(owner: object, name: str, choices: tuple[str, ...]) -> str:
    """Check that ``owner.name`` is one of ``choices``."""
    x = getattr(owner, name)
    if x not in choices:
        raise field_error(owner, name, f"must be one of {', '.join(choices)}, got {x!r}")
    return x
