"""The ``swarm-relnav`` command line (DESIGN.md section 5.1).

Subcommands live in `agents.commands`, one module each. A user mistake (a bad
option, a `swarm_relnav.errors.RelnavError`, a file that cannot be read or
written) ends the command with one line on stderr and exit status 2, never a
traceback. A library's detail that does not fit that line (Zenoh's Rust
source locations, a parser's dump) is logged at ``--log-level DEBUG``.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import pkgutil
import sys
from collections.abc import Sequence

from swarm_relnav.errors import RelnavError, one_line

from . import commands

log = logging.getLogger("swarm_relnav")


def _command_modules() -> list:
    mods = []
    for info in pkgutil.iter_modules(commands.__path__):
        if info.name.startswith("_"):
            continue
        mods.append(importlib.import_module(f"{commands.__name__}.{info.name}"))
    return sorted(mods, key=lambda m: m.NAME)


class _Parser(argparse.ArgumentParser):
    """An `argparse.ArgumentParser` whose errors are one line, exit 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="swarm-relnav",
        description="Relative navigation for GNSS-denied UAV/UGV swarms.",
    )
    parser.add_argument(
        "--log-level", default="WARNING", choices=["DEBUG", "INFO", "WARNING", "ERROR"],
        help="logging threshold (default WARNING)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for mod in _command_modules():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(command_run=mod.run)
    return parser


def synopsis(width: int = 100) -> str:
    """Every command's usage, wrapped at ``width`` columns: the README's "Command line"
    block (tests/test_cli_synopsis.py compares the two).

    argparse offers no public way to list a parser's subcommands and actions; this reads its
    `_actions`, `_SubParsersAction` and `_mutually_exclusive_groups`, which the standard
    library's own help formatter uses and which have stayed as they are since Python 3.2."""
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    blocks = [f"{parser.prog} [--log-level {{DEBUG,INFO,WARNING,ERROR}}] COMMAND ..."]
    for p in sub.choices.values():
        fmt = argparse.HelpFormatter(p.prog, width=width)
        fmt.add_usage(None, [a for a in p._actions if "-h" not in a.option_strings],
                      p._mutually_exclusive_groups, prefix="")
        blocks.append(fmt.format_help().strip("\n"))
    return "\n".join(blocks)


def _fail(command: str, message: str, detail: str | None = None) -> int:
    line = one_line(message)
    if detail is not None and one_line(detail) != line or line != message:
        log.debug("%s: %s", command, detail or message)
    print(f"swarm-relnav {command}: error: {line}", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:          # --help, or a usage error already printed
        return exc.code if isinstance(exc.code, int) else 2
    logging.basicConfig(level=args.log_level, format="%(levelname)s %(name)s: %(message)s",
                        force=True)
    try:
        return int(args.command_run(args) or 0)
    except RelnavError as exc:
        return _fail(args.command, str(exc))
    except IsADirectoryError as exc:
        return _fail(args.command, f"{exc.filename}: is a folder, not a file")
    except FileNotFoundError as exc:
        return _fail(args.command, f"no such file or folder: {exc.filename}")
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        return _fail(args.command, f"{where}{exc.strerror or exc}")
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
