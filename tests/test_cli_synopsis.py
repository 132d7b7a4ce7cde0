"""The README's command synopsis is the parser's: a new option cannot be left out of it."""

from __future__ import annotations

import re

from conftest import REPO

from agents.cli import synopsis


def test_readme_synopsis_is_generated_from_the_parser():
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    m = re.search(r"## Command line\n\n<!-- generated from the parser.*?-->\n```\n(.*?)```\n",
                  readme, re.S)
    assert m is not None, "README.md: no generated block under '## Command line'"
    assert m[1] == synopsis() + "\n", (
        "README.md's synopsis is stale: regenerate it with "
        "python3 -c 'from agents.cli import synopsis; print(synopsis())'")


def test_synopsis_names_every_option():
    text = synopsis()
    for option in ("--start-in", "--mavlink-system-id", "--multicast", "--connect-timeout",
                   "--count", "--mode", "--seed", "--force", "--list"):
        assert option in text, option
