"""Argument types and output checks the commands share: each turns a mistake into one line.

The ``type=`` functions raise `argparse.ArgumentTypeError`, which the parser
reports as ``swarm-relnav CMD: error: argument --X: ...``. The output checks
run before any work starts and raise `ConfigError` naming the option.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
from pathlib import Path

from swarm_relnav.errors import ConfigError

__all__ = ["MAX_DURATION_S", "seed", "duration_s", "timeout_s",
           "check_out_file", "prepare_out_dir"]

#: The longest simulated or wall-clock duration a command accepts, s (one week).
MAX_DURATION_S = 7 * 24 * 3600.0
#: The largest seed: NumPy seeds are non-negative; 2**63 - 1 keeps them a TOML integer.
_MAX_SEED = 2**63 - 1


def seed(text: str) -> int:
    """A random seed: an integer 0 .. 2**63 - 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 0 <= value <= _MAX_SEED:
        raise argparse.ArgumentTypeError(f"{value} must be an integer from 0 to 2**63 - 1")
    return value


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} must be finite")
    return value


def duration_s(text: str) -> float:
    """A duration in s: > 0 and at most `MAX_DURATION_S`."""
    value = _number(text)
    if not 0.0 < value <= MAX_DURATION_S:
        raise argparse.ArgumentTypeError(
            f"{value:g} s must be > 0 and at most a week ({MAX_DURATION_S:.0f} s)")
    return value


def timeout_s(text: str) -> float:
    """A timeout in s: 0 (wait for ever) up to `MAX_DURATION_S`."""
    value = _number(text)
    if not 0.0 <= value <= MAX_DURATION_S:
        raise argparse.ArgumentTypeError(
            f"{value:g} s must be >= 0 (0: wait for ever) and at most a week")
    return value


def check_out_file(path: str | Path, option: str) -> Path:
    """``path`` as a file to write: its folder must exist and be writable, it no folder."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise ConfigError(f"{option} {p}: is a folder, not a file")
    if not parent.is_dir():
        raise ConfigError(f"{option} {p}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise ConfigError(f"{option} {p}: not writable")
    return p


def prepare_out_dir(path: str | Path, option: str, *, default: bool, force: bool) -> Path:
    """Make ``path`` an empty folder for one run, before the run starts.

    A folder the command chose itself (``default``) is cleared and rewritten,
    so the same command can be typed twice. A folder the user named that
    holds anything is refused unless ``force`` (then it is cleared too).
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ConfigError(f"{option} {p}: is a file, not a folder")
    if p.is_dir() and any(p.iterdir()):
        if not (default or force):
            raise ConfigError(f"{option} {p}: holds files of another run; give an empty or "
                              "new folder, or --force to replace them")
        _clear(p, option)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{option} {p}: cannot create the folder: "
                          f"{exc.strerror or exc}") from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise ConfigError(f"{option} {p}: folder not writable")
    return p


def _clear(p: Path, option: str) -> None:
    try:
        for child in p.iterdir():
            if child.is_dir() and not child.is_symlink():
                shutil.rmtree(child)
            else:
                child.unlink()
    except OSError as exc:
        raise ConfigError(f"{option} {p}: cannot clear the folder: "
                          f"{exc.strerror or exc}: {exc.filename}") from None
