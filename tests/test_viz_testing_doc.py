"""The `relnav` pytest plugin: docs/testing.md's example runs as it stands, the plugin is
declared for pytest11 and imports nothing of the project until a fixture is used."""

from __future__ import annotations

import importlib.metadata
import os
import re
import subprocess
import sys
import tomllib

import pytest

from tests.conftest import REPO

DOC = REPO / "docs" / "testing.md"


def example_block() -> str:
    text = DOC.read_text(encoding="utf-8")
    m = re.search(r"<!-- relnav-example -->\n```python\n(.*?)```", text, re.S)
    assert m, "docs/testing.md has no relnav-example block"
    return m.group(1)


def test_pyproject_registers_the_plugin_for_pytest11():
    doc = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    assert doc["project"]["entry-points"]["pytest11"] == {"relnav": "agents.testing.plugin"}


def test_the_plugin_module_imports_nothing_of_the_project():
    code = ("import sys, agents.testing.plugin as p; "
            "bad = [m for m in sys.modules if m.startswith(('zenoh', 'swarm_relnav', "
            "'agents.testing.harness', 'numpy'))]; print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                       env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.slow
def test_the_docs_example_passes(tmp_path):
    """The block as a user's test file, run by pytest in a fresh process (plugin from the
    installed entry point, or by name from this source tree)."""
    test_file = tmp_path / "test_camera_example.py"
    test_file.write_text(example_block(), encoding="utf-8")
    installed = any(ep.value == "agents.testing.plugin"
                    for ep in importlib.metadata.entry_points(group="pytest11"))
    plugin = [] if installed else ["-p", "agents.testing.plugin"]
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        *plugin, str(test_file)], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300, env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert r.returncode == 0 and "1 passed" in r.stdout, r.stdout[-3000:] + r.stderr[-2000:]
