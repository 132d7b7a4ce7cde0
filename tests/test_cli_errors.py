"""Every user mistake at the command line ends in one line on stderr and exit status 2.

The table runs the command line in-process (`agents.cli.main`); a few rows run
again as real processes, where a traceback would also show. Each row names a
fragment the line must hold (the file, option or value that is wrong).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO

from agents.cli import main


@pytest.fixture(scope="module")
def bad(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("bad")
    (d / "folder").mkdir()
    (d / "full").mkdir()
    (d / "full" / "old.png").write_text("x")
    (d / "file.txt").write_text("x")
    (d / "broken.toml").write_text('name = "x"\n[[[')
    text = (REPO / "agents" / "scenarios" / "paper_circle.toml").read_text()
    (d / "escape.toml").write_text(text.replace('name = "paper_circle"',
                                                'name = "../../escape"'))
    (d / "parse.json5").write_text('{ mode: "peer", bogus')
    (d / "type.json5").write_text("{ mode: 3 }")
    return d


# (argv with {d} for the fixture's folder, a fragment the error line must contain)
CASES = [
    ("sim --seed -1", "--seed: -1"),
    ("sim --seed x", "--seed: 'x'"),
    ("sim {d}/folder", "is a folder"),
    ("sim --out /proc/x --duration 1", "--out /proc/x: cannot create"),
    ("sim --out {d}/file.txt --duration 1", "is a file"),
    ("sim --out {d}/full --duration 1", "--force"),
    ("sim --mcap /proc/x/run.mcap --duration 1", "--mcap /proc/x/run.mcap"),
    ("sim nosuch", "no scenario named 'nosuch'"),
    ("sim {d}/broken.toml", "broken.toml: not valid TOML"),
    ("sim {d}/escape.toml", "name: '../../escape' is not a valid id"),
    ("sim --duration 1e12", "at most a week"),
    ("sim --duration -1", "--duration"),
    ("sim --duration nan", "must be finite"),
    ("sim --set foo", "expected KEY=VALUE"),
    ("sim --set imu.rate_hz=20000", "imu.rate_hz: 20000.0 Hz is above 10000 Hz"),
    ("sim --set uavs.x=1", "uavs: unknown key"),
    ("sim --no-such-option", "unrecognized arguments"),
    ("agent uav --id uav1 --seed -1", "--seed: -1"),
    ("agent uav --id nosuch", "no agent 'nosuch'"),
    ("agent ugv --id uav1", "is a uav"),
    ("agent uav --id uav1 --speed 0", "--speed"),
    ("agent uav --id uav1 --mavlink bogus://x", "bogus://x"),
    ("agent uav --id uav1 --scenario {d}/folder", "is a folder"),
    ("agent uav --id uav1 --zenoh-config {d}/parse.json5",
     "parse.json5: invalid Zenoh configuration: line 1, column 9"),
    ("agent uav --id uav1 --connect-timeout -1", "--connect-timeout"),
    ("agent uav --id uav1 --connect nonsense", "--connect: 'nonsense'"),
    ("agent", "the following arguments are required"),
    ("echo --zenoh-config {d}/type.json5", "line 1, column 9: invalid type: integer `3`"),
    ("echo --zenoh-config {d}/nosuch.json5", "no such file"),
    ("echo a//b", "a//b"),
    ("echo --listen tcp/127.0.0.1:99999", "invalid port value"),
    ("echo --count 0", "--count"),
    ("router --listen foo/127.0.0.1:1", "foo"),
    ("router --listen tcp/127.0.0.1:99999", "invalid port value"),
    ("bench --only NOSUCHROW", "benchmarks: "),
    ("bench --json /proc/x/bench.json", "folder /proc/x does not exist"),
    ("bench --json {d}/folder", "is a folder"),
    ("campaign paper_circle --seeds x", "--seeds 'x'"),
    ("campaign {d}/folder", "is a folder"),
    ("view --port 99999", "--port"),
    ("--log-level NOPE sim", "--log-level"),
    ("", "required"),
]


def _argv(text: str, d: Path) -> list[str]:
    return text.format(d=d).split()


def _check_line(err: str, fragment: str) -> None:
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and ".rs:" not in err and ".cargo" not in err, err
    assert lines[0].startswith("swarm-relnav"), err
    assert fragment in lines[0], err


@pytest.mark.parametrize(("argv", "fragment"), CASES, ids=[c[0] or "(none)" for c in CASES])
def test_one_line_exit_2(argv, fragment, bad, capsys, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    assert main(_argv(argv, bad)) == 2
    _check_line(capsys.readouterr().err, fragment)


def test_zenoh_detail_only_at_debug(capsys):
    assert main(["--log-level", "DEBUG", "echo", "a//b"]) == 2
    err = capsys.readouterr().err
    assert ".rs:" in err                       # Zenoh's own detail, in a DEBUG line
    assert err.strip().splitlines()[-1].startswith("swarm-relnav echo: error: ")
    assert ".rs:" not in err.strip().splitlines()[-1]


@pytest.mark.processes
@pytest.mark.parametrize(("argv", "fragment"), [
    ("sim --seed -1", "--seed: -1"),
    ("agent uav --id uav1 --seed -1", "--seed: -1"),
    ("echo --zenoh-config {d}/parse.json5", "line 1, column 9"),
    ("router --listen tcp/127.0.0.1:99999", "invalid port value"),
])
def test_one_line_exit_2_process(argv, fragment, bad, tmp_path):
    p = subprocess.run([sys.executable, "-m", "agents", *_argv(argv, bad)], cwd=tmp_path,
                       env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, p.stderr
    _check_line(p.stderr, fragment)
