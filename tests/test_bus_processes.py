"""Bus across processes: client -> router -> client, each its own OS process, on loopback."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time

import pytest

from swarm_relnav.bus import RelnavBus, fix_key, zenoh_config
from tests.conftest import REPO, ChildProcess, free_tcp_port, wait_matched

pytestmark = pytest.mark.processes

# A client that declares a UGV liveliness token and publishes one laser fix every 20 ms;
# it says "ready" when the token is declared and "published 10" after the tenth fix.
PUBLISHER = """
import sys, time
import numpy as np
from swarm_relnav.bus import RelnavBus, zenoh_config
from swarm_relnav.wire import RelativeFix
conf = zenoh_config("client", connect=[sys.argv[1]], config_file=sys.argv[2] or None)
with RelnavBus.open(conf) as bus:
    bus.declare_alive("ugv", "ugv1")
    print("ready", flush=True)
    seq = 0
    try:
        while True:
            bus.publish_fix(RelativeFix("ugv1", seq, time.time(), "laser", "uav1",
                np.array([8.0, 0.0, -5.0]), np.eye(3) * 0.01, np.array([8.0, 0.0, -5.0]),
                np.zeros(3), 12, 1, 0.9))
            seq += 1
            if seq == 10:
                print("published 10", flush=True)
            time.sleep(0.02)
    except KeyboardInterrupt:
        pass
"""


def router_cmd(port: int, console_script: bool = False) -> list[str]:
    base = [shutil.which("swarm-relnav")] if console_script else [sys.executable, "-m", "agents"]
    return [*base, "router", "--listen", f"tcp/127.0.0.1:{port}"]


def publisher_cmd(endpoint: str, config_file: str = "") -> list[str]:
    return [sys.executable, "-c", PUBLISHER, endpoint, config_file]


def echo_cmd(endpoint: str, *extra: str) -> list[str]:
    return [sys.executable, "-m", "agents", "echo", "relnav/default/fix/**", "--mode", "client",
            "--connect", endpoint, *extra]


def test_client_router_client_with_echo():
    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    with ChildProcess(router_cmd(port)) as router:
        assert router.line().endswith(f"listening on {ep}")
        with ChildProcess(echo_cmd(ep)) as echo, ChildProcess(publisher_cmd(ep)) as pub:
            assert pub.line() == "ready"
            lines = [json.loads(echo.line()) for _ in range(3)]
            assert pub.stop() == 0
            # A payload that fails validation becomes an error line; echo goes on.
            with RelnavBus.open(zenoh_config("client", connect=[ep])) as bus:
                bad = bus.session.declare_publisher(fix_key("laser", "ugv1", "uav1"))
                wait_matched(bad)
                bad.put(b"\xc1")
                line = json.loads(echo.expect(r'"error"').string)
                bad.undeclare()
            assert echo.stop(signal.SIGINT) == 0
        assert router.stop(signal.SIGTERM) == 0
    seqs = [d["seq"] for d in lines]
    assert seqs == list(range(seqs[0], seqs[0] + 3))
    assert all(d["key"] == "relnav/default/fix/laser/ugv1/uav1" and d["type"] == "fix"
               and d["cov_n"][0] == 0.01 for d in lines)
    assert line == {"error": line["error"], "key": "relnav/default/fix/laser/ugv1/uav1"}
    assert line["error"].startswith("MalformedError")


def test_console_router_late_joiner_and_liveliness_lease(tmp_path):
    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    lease_ms = 1000
    cfg = tmp_path / "short-lease.json5"
    cfg.write_text(f"{{transport: {{link: {{tx: {{lease: {lease_ms}, keep_alive: 4}}}}}}}}")
    with ChildProcess(router_cmd(port, console_script=True)) as router:
        router.line()
        with ChildProcess(publisher_cmd(ep, str(cfg))) as pub:
            assert pub.line() == "ready"
            pub.expect(r"^published 10$")  # we join a publisher that is already running
            with RelnavBus.open(zenoh_config("client", connect=[ep])) as bus:
                watcher = bus.watch_alive("ugv")
                sub = bus.subscribe_fixes("uav1")
                ev = watcher.get(timeout=10)
                assert (ev.event, ev.agent_id) == ("join", "ugv1")
                first = sub.get(timeout=10)
                assert first.seq_status == "first" and first.msg.seq > 0 and first.lost == 0
                while sub.delivered < 10:
                    assert sub.get(timeout=5) is not None
                # Frozen, not closed: no FIN on the socket, only the lease can tell.
                pub.send_signal(signal.SIGSTOP)
                t_stop = time.monotonic()
                ev = watcher.get(timeout=10)
                waited_s = time.monotonic() - t_stop
                assert (ev.event, ev.agent_id) == ("leave", "ugv1")
                assert waited_s <= lease_ms / 1000 + 0.5
                assert bus.counters().lost == 0 and bus.counters().decode_errors == 0
            pub.kill()
        assert router.stop(signal.SIGINT) == 0


def test_clean_leave_is_immediate():
    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    with ChildProcess(router_cmd(port)) as router:
        router.line()
        with RelnavBus.open(zenoh_config("client", connect=[ep])) as bus:
            watcher = bus.watch_alive()
            with ChildProcess(publisher_cmd(ep)) as pub:
                assert pub.line() == "ready"
                assert watcher.get(timeout=10).event == "join"
                t0 = time.monotonic()
                assert pub.stop(signal.SIGINT) == 0
                ev = watcher.get(timeout=10)
                assert ev.event == "leave" and time.monotonic() - t0 < 5
        assert router.stop() == 0


def test_router_bad_endpoint_is_one_line_error():
    r = subprocess.run([sys.executable, "-m", "agents", "router", "--listen", "127.0.0.1:7447"],
                       cwd=REPO, capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "--listen" in r.stderr and "Traceback" not in r.stderr
