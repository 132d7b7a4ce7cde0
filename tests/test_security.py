"""The generated access control at work: a router as its own process, sessions as identities.

The router (``python -m agents router``, and ``zenohd`` where it is installed)
runs the configuration `swarm-relnav acl swarm_large --out DIR` wrote, from a
scratch directory holding the throw-away passwords, CA and certificates these
tests make. A message "cannot be delivered" when a legitimate message of the
same type and priority, put by the same session on a sibling key *after* it,
arrives while it never does: one session's puts reach the router in order
(the sibling's priority is never above the forbidden one's), so the router has
judged the forbidden one first.
"""

from __future__ import annotations

import datetime
import ipaddress
import itertools
import json
import os
import queue
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from agents.acl import OBSERVER
from agents.cli import main as cli_main
from agents.scenario import load_scenario
from swarm_relnav.bus import (
    BusError,
    Received,
    RelnavBus,
    Subscription,
    alive_subscription_key,
    key_of,
    state_key,
    swarm_keyexpr,
    zenoh_config,
)
from swarm_relnav.radio import anchor_set_id
from swarm_relnav.wire import Health, NavState, RelativeFix, Scan
from tests.conftest import (
    AGENTS,
    ChildProcess,
    free_tcp_port,
    make_fix,
    make_health,
    make_scan,
    make_state,
    wait_matched,
)

pytestmark = pytest.mark.processes

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs" / "zenoh"
WAIT_S = 20.0   # s: a deadline, reached only on failure (the machine may be loaded)
_marker = itertools.count(1)


# ---------------------------------------------------------------------------- messages
# conftest's valid messages, each with a ``t`` that marks it uniquely (the bus numbers them).
def fix(src: str, kind: str = "laser", target: str = "uav1") -> RelativeFix:
    return make_fix(src=src, kind=kind, target=target, t=float(next(_marker)))


def state(src: str, role: str) -> NavState:
    return make_state(src=src, role=role, t=float(next(_marker)))


def health(src: str) -> Health:
    return make_health(src=src, t=float(next(_marker)))


def scan(src: str) -> Scan:
    return make_scan(src=src, t=float(next(_marker)))


class Seen:
    """Every sample a subscription delivered, kept; waits with a deadline."""

    def __init__(self, sub: Subscription) -> None:
        self.sub = sub
        self.all: list[Received] = []

    def wait(self, predicate: Callable[[Received], bool], what: str,
             timeout_s: float = WAIT_S) -> Received:
        for r in self.all:
            if predicate(r):
                return r
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            r = self.sub.get(timeout=left)
            if r is not None:
                self.all.append(r)
                if predicate(r):
                    return r
        raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")

    def keys(self) -> set[str]:
        return {r.key for r in self.all}


def arrives(msg) -> Callable[[Received], bool]:
    key = key_of(msg)
    return lambda r: r.key == key and r.msg is not None and r.msg.t == msg.t


def until_delivered(bus: RelnavBus, make: Callable[[], object], *seen: Seen) -> None:
    """Publish fresh messages until one arrives at every ``seen``: the routes are up."""
    deadline = time.monotonic() + WAIT_S
    while True:
        msg = make()
        bus.publish(msg)
        try:
            for s in seen:
                s.wait(arrives(msg), f"{key_of(msg)} at t={msg.t}", timeout_s=0.1)
            return
        except AssertionError:
            if time.monotonic() > deadline:
                raise


def cannot_deliver(bus: RelnavBus, forbidden, sibling, seen: Seen) -> None:
    """``forbidden`` never arrives at ``seen`` although ``sibling``, put after it, does."""
    bus.publish(forbidden)
    bus.publish(sibling)
    seen.wait(arrives(sibling), f"{key_of(sibling)} after {key_of(forbidden)}")
    assert not any(r.key == key_of(forbidden) for r in seen.all), key_of(forbidden)


class Alive:
    """A liveliness watcher whose events are kept; waits with a deadline."""

    def __init__(self, watcher) -> None:
        self.watcher = watcher
        self.events: list = []

    def until(self, *wanted: tuple[str, str], timeout_s: float = WAIT_S) -> set:
        """Wait until every (role, id) of ``wanted`` is alive; returns the alive set."""
        deadline = time.monotonic() + timeout_s
        while not set(wanted) <= self.watcher.alive():
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"not alive in {timeout_s:g} s: "
                                     f"{set(wanted) - self.watcher.alive()}")
            ev = self.watcher.get(timeout=min(left, 0.05))
            if ev is not None:
                self.events.append(ev)
        return self.watcher.alive()

    def joined(self) -> set[tuple[str, str]]:
        while (ev := self.watcher.get(timeout=0)) is not None:
            self.events.append(ev)
        return {(e.role, e.agent_id) for e in self.events if e.event == "join"}


# ------------------------------------------------------------------------------ router
ROUTERS = ["agents", "zenohd"]


class Router:
    """A router process on ``endpoint`` with ``config``; stopped by pid."""

    def __init__(self, kind: str, config: Path, endpoint: str, cwd: Path) -> None:
        if kind == "agents":
            argv = [sys.executable, "-m", "agents", "router", "--zenoh-config", str(config),
                    "--listen", endpoint]
        else:
            argv = [shutil.which("zenohd"), "-c", str(config), "-l", endpoint]
        self.p = subprocess.Popen(argv, cwd=cwd, env={**os.environ, "PYTHONPATH": str(REPO)},
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        port = int(endpoint.rsplit(":", 1)[1])
        deadline = time.monotonic() + 30.0
        while True:
            if self.p.poll() is not None:
                raise AssertionError(f"router exited {self.p.returncode}: {self.p.stderr.read()}")
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                return
            except OSError:
                if time.monotonic() > deadline:
                    self.close()
                    raise AssertionError(f"router not listening on {endpoint} in 30 s") from None
                time.sleep(0.02)

    def stop(self) -> int:
        """SIGINT by pid; the exit status (killed after 10 s)."""
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGINT)
        try:
            return self.p.wait(10.0)
        except subprocess.TimeoutExpired:
            self.close()
            raise AssertionError("router ignored SIGINT") from None

    def close(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
        self.p.wait()
        self.p.stderr.close()


@pytest.fixture(params=ROUTERS)
def router_kind(request) -> str:
    if request.param == "zenohd" and shutil.which("zenohd") is None:
        pytest.skip("zenohd is not installed (not on PATH): the same tests ran against "
                    "python -m agents router")
    return request.param


def generate(out: Path, *flags: str) -> None:
    assert cli_main(["acl", "swarm_large", *flags, "--out", str(out)]) == 0


def client(out: Path, identity: str, endpoint: str, mode: str = "client", **inserts) -> RelnavBus:
    """A session of ``identity`` from its generated client config, on ``endpoint``."""
    listen = [f"tcp/127.0.0.1:{free_tcp_port()}"] if mode == "peer" else []
    conf = zenoh_config(mode, connect=[endpoint], listen=listen,
                        config_file=out / f"client-{identity}.json5")
    for key, value in inserts.items():
        conf.insert_json5(key, json.dumps(value))
    return RelnavBus.open(conf)


@pytest.fixture
def usrpwd(tmp_path, router_kind):
    """(acl dir, endpoint): a router with the generated user/password ACL of swarm_large."""
    out = tmp_path / "acl"
    generate(out)
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    router = Router(router_kind, out / "router-secure.json5", ep, tmp_path)
    try:
        yield out, ep
        assert router.stop() == 0 or router_kind == "zenohd"
    finally:
        router.close()


def radio_anchor_set() -> str:
    """The id of swarm_large's one anchor set, under which its radio host sends fixes."""
    sc = load_scenario("swarm_large")
    (anchors,) = sc.radio.schedule.build().anchor_sets()
    return anchor_set_id(anchors)


# ------------------------------------------------------------------------------- tests
def test_ugv1_cannot_deliver_as_another_identity_and_each_own_traffic_flows(usrpwd):
    """Given the swarm_large ACL, when ugv1's credentials put a fix under ugv2, a state as
    uav2, a health and a scan as ugv2, a radio fix under the anchor set and tokens as ugv2,
    then none is delivered, while ugv1's, uav1's and the radio host's own traffic is."""
    out, ep = usrpwd
    aset = radio_anchor_set()
    with client(out, OBSERVER, ep) as obs, client(out, "uav1", ep) as uav, \
            client(out, "ugv1", ep) as ugv, client(out, "beacon1", ep) as radio:
        seen = Seen(obs.subscribe(swarm_keyexpr()))
        fixes = Seen(uav.subscribe_fixes("uav1"))
        alive = Alive(obs.watch_alive())
        until_delivered(ugv, lambda: fix("ugv1"), seen, fixes)
        cannot_deliver(ugv, fix("ugv2"), fix("ugv1"), seen)
        cannot_deliver(ugv, fix("ugv2", target="unknown"), fix("ugv1", target="unknown"), fixes)
        cannot_deliver(ugv, fix(aset, kind="radio"), fix("ugv1"), fixes)
        cannot_deliver(ugv, fix("ugv1", kind="radio"), fix("ugv1"), fixes)
        cannot_deliver(ugv, state("uav2", "uav"), state("ugv1", "ugv"), seen)
        cannot_deliver(ugv, health("ugv2"), health("ugv1"), seen)
        cannot_deliver(ugv, scan("ugv2"), scan("ugv1"), seen)
        # Tokens: two forbidden ones (another id; its own id under another role), then its own.
        ugv.declare_alive("ugv", "ugv2")
        ugv.declare_alive("uav", "ugv1")
        ugv.declare_alive("ugv", "ugv1")
        alive.until(("ugv", "ugv1"))
        # The radio host: its tokens, its fixes under the anchor set, its state.
        radio.declare_alive("beacon", "beacon1")
        radio.declare_alive("radio", aset)
        alive.until(("beacon", "beacon1"), ("radio", aset))
        until_delivered(radio, lambda: fix(aset, kind="radio"), fixes, seen)
        until_delivered(radio, lambda: state("beacon1", "beacon"), seen)
        # uav1's own token, state and health.
        uav.declare_alive("uav", "uav1")
        alive.until(("uav", "uav1"))
        until_delivered(uav, lambda: state("uav1", "uav"), seen)
        until_delivered(uav, lambda: health("uav1"), seen)
        # A session started now asks the router for every token alive.
        legit = {("ugv", "ugv1"), ("beacon", "beacon1"), ("radio", aset), ("uav", "uav1")}
        with client(out, "uav2", ep) as newcomer:
            late = Alive(newcomer.watch_alive())
            assert late.until(*legit) == legit
            assert alive.joined() == legit and late.joined() == legit


def test_each_identity_receives_what_its_role_needs_only(usrpwd):
    """Given the ACL, uav1 gets the fixes for itself and healths but no states and no
    fixes for uav2; ugv1 gets states but no fixes."""
    out, ep = usrpwd
    with client(out, "uav1", ep) as uav, client(out, "ugv1", ep) as ugv, \
            client(out, "ugv2", ep) as ugv2:
        uav_all = Seen(uav.subscribe(swarm_keyexpr()))
        ugv_all = Seen(ugv.subscribe(swarm_keyexpr()))
        until_delivered(ugv2, lambda: fix("ugv2"), uav_all)
        until_delivered(ugv2, lambda: state("ugv2", "ugv"), ugv_all)
        cannot_deliver(ugv2, fix("ugv2", target="uav2"), fix("ugv2"), uav_all)
        cannot_deliver(ugv2, state("ugv2", "ugv"), health("ugv2"), uav_all)
        cannot_deliver(ugv2, fix("ugv2"), state("ugv2", "ugv"), ugv_all)
        assert {k.split("/")[2] for k in uav_all.keys()} == {"fix", "health"}
        assert {k.split("/")[2] for k in ugv_all.keys()} == {"state"}


def test_a_peer_mode_session_gets_no_more_than_its_identity(usrpwd):
    """Given ugv1's credentials in a peer-mode session linked to the router, its puts as
    ugv2 or uav2 are dropped and it receives no fixes, as in client mode."""
    out, ep = usrpwd
    with client(out, OBSERVER, ep) as obs, client(out, "ugv1", ep, mode="peer") as peer, \
            client(out, "ugv2", ep) as ugv2:
        seen = Seen(obs.subscribe(swarm_keyexpr()))
        got = Seen(peer.subscribe(swarm_keyexpr()))
        until_delivered(peer, lambda: fix("ugv1"), seen)
        cannot_deliver(peer, fix("ugv2"), fix("ugv1"), seen)
        cannot_deliver(peer, state("uav2", "uav"), state("ugv1", "ugv"), seen)
        until_delivered(ugv2, lambda: state("ugv2", "ugv"), got)
        cannot_deliver(ugv2, fix("ugv2", target="unknown"), state("ugv2", "ugv"), got)


class Echoed:
    """The JSON lines an ``echo`` process printed, kept; waits with a deadline."""

    def __init__(self, proc: ChildProcess) -> None:
        self.proc = proc
        self.all: list[dict] = []

    def _take(self, timeout_s: float) -> None:
        try:
            line = self.proc.lines.get(timeout=timeout_s)
        except queue.Empty:
            return
        if line is None:
            self.proc.lines.put(None)
            raise AssertionError(f"echo ended: {self.proc.stderr_tail()[-2000:]}")
        self.all.append(json.loads(line))

    def printed(self, msg) -> bool:
        return any(d.get("key") == key_of(msg) and d.get("t") == msg.t for d in self.all)

    def wait(self, msg, timeout_s: float = WAIT_S) -> None:
        deadline = time.monotonic() + timeout_s
        while not self.printed(msg):
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"echo did not print {key_of(msg)} at t={msg.t}")
            self._take(min(left, 0.05))


def test_echo_and_view_log_in_as_the_read_only_observer(usrpwd, spawn):
    """Given the swarm_large ACL and `view` and `echo` started with the generated
    observer config, when ugv1 publishes, then both receive its messages; when the
    observer's credentials put a fix as ugv1, a state and a health, none is delivered."""
    out, ep = usrpwd
    as_observer = ["--zenoh-config", str(out / f"client-{OBSERVER}.json5"), "--connect", ep]
    view = spawn([*AGENTS, "view", "--port", "0", *as_observer])
    view.expect(r"view: ws://\S+ swarm default", timeout_s=60)
    with client(out, "ugv1", ep) as ugv, client(out, OBSERVER, ep) as obs:
        # view's subscription has reached the router and ugv1's session.
        probe = ugv.session.declare_publisher(state_key("ugv1"))
        wait_matched(probe, WAIT_S)
        probe.undeclare()
        echo = Echoed(spawn([*AGENTS, "echo", swarm_keyexpr(), *as_observer]))
        deadline = time.monotonic() + WAIT_S
        while True:
            sent = ugv.publish(fix("ugv1"))
            try:
                echo.wait(sent, timeout_s=0.2)
                break
            except AssertionError:
                if time.monotonic() > deadline:
                    raise
        legit = [ugv.publish(m) for m in (fix("ugv1"), state("ugv1", "ugv"), scan("ugv1"),
                                          health("ugv1"))]
        for m in legit:
            echo.wait(m)
        # The observer's session sends its puts (it knows echo's subscription) ...
        probe = obs.session.declare_publisher(state_key(OBSERVER))
        wait_matched(probe, WAIT_S)
        probe.undeclare()
        forbidden = []
        for _ in range(10):
            forbidden += [obs.publish(m) for m in (fix("ugv1"), state(OBSERVER, "uav"),
                                                   health(OBSERVER))]
            echo.wait(ugv.publish(state("ugv1", "ugv")))
        # ... and the router has judged them when it answers a later query of that session.
        list(obs.session.liveliness().get(alive_subscription_key(None)))
        echo.wait(ugv.publish(state("ugv1", "ugv")))
        assert not [m for m in forbidden if echo.printed(m)]
        assert echo.proc.stop() == 0
    assert view.stop() == 0
    summary = view.expect(r"view: forwarded (\d+), undecodable 0, dropped 0, lost 0")
    assert int(summary[1]) >= len(legit) + 11


def test_a_session_without_valid_credentials_cannot_open(usrpwd):
    out, ep = usrpwd
    with pytest.raises(BusError):
        RelnavBus.open(zenoh_config("client", connect=[ep], config_file=CONFIGS / "client.json5"))
    with pytest.raises(BusError):
        client(out, "ugv1", ep, **{"transport/auth/usrpwd/password": "guess"})
    # A peer opens without any link unless told to fail: with exit_on_failure it cannot open.
    with pytest.raises(BusError):
        client(out, "ugv1", ep, mode="peer", **{"transport/auth/usrpwd/password": "guess",
                                                 "connect/exit_on_failure": True,
                                                 "connect/timeout_ms": 2000})


@pytest.mark.slow
def test_agents_fly_through_the_generated_acl(tmp_path):
    """Given `acl` for a 30 s paper_circle, a router with it and a UGV and a UAV agent as
    clients with their generated configs, when they agree on the epoch over the router and
    fly, then the UAV fuses the UGV's laser fixes: the ACL lets through what the roles use."""
    text = (REPO / "configs" / "scenarios" / "paper_circle.toml").read_text()
    scenario = tmp_path / "paper_30s.toml"
    scenario.write_text(re.sub(r"^duration_s = .*$", "duration_s = 30.0", text, flags=re.M))
    out = tmp_path / "acl"
    assert cli_main(["acl", str(scenario), "--out", str(out)]) == 0
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    router = Router("agents", out / "router-secure.json5", ep, tmp_path)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    agents = []
    try:
        for role, aid in (("ugv", "ugv1"), ("uav", "uav1")):
            agents.append(subprocess.Popen(
                [sys.executable, "-m", "agents", "agent", role, "--id", aid, "--scenario",
                 str(scenario), "--speed", "5", "--zenoh-config", str(out / f"client-{aid}.json5"),
                 "--connect", ep, "--start-in", "2", "--out", str(tmp_path / "run")],
                cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                text=True))
        outputs = [a.communicate(timeout=90.0) for a in agents]
        assert [a.returncode for a in agents] == [0, 0], [err for _, err in outputs]
        assert router.stop() == 0
    finally:
        for a in agents:
            if a.poll() is None:
                a.kill()
            a.communicate()
        router.close()
    starts = [re.search(r"agent \S+ \(\w+\) epoch ([0-9.]+) \((\w+)", o) for o, _ in outputs]
    assert all(starts), outputs
    assert starts[0][1] == starts[1][1] and sorted(m[2] for m in starts) == ["adopted", "opened"]
    uav = json.loads((tmp_path / "run" / "metrics-uav1.json").read_text())["uavs"]["uav1"]
    ugv = json.loads((tmp_path / "run" / "metrics-ugv1.json").read_text())["ugvs"]["ugv1"]
    # How many are fused depends on the machine keeping up with 5x real time (see
    # test_agent_processes); what the ACL decides is whether they pass at all.
    assert ugv["fixes_published"] >= 80     # two plane crossings per circuit, ~5 scans each
    assert uav["fixes_fused"]["laser"] > 0


# -------------------------------------------------------------------------------- TLS
def _name(cn: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _write(path: Path, key, cert) -> None:
    path.with_suffix(".key").write_bytes(key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption()))
    path.with_suffix(".pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))


def make_pki(directory: Path, clients: list[str]) -> None:
    """A one-day CA, a router certificate (CN router) for localhost/127.0.0.1 and one client
    certificate ``CN.pem``/``CN.key`` per common name."""
    directory.mkdir(parents=True)
    now = datetime.datetime.now(datetime.UTC)
    ca_key = ec.generate_private_key(ec.SECP256R1())

    def builder(cn: str, issuer: x509.Name, public_key):
        return (x509.CertificateBuilder().subject_name(_name(cn)).issuer_name(issuer)
                .public_key(public_key).serial_number(x509.random_serial_number())
                .not_valid_before(now - datetime.timedelta(minutes=5))
                .not_valid_after(now + datetime.timedelta(days=1)))

    ca = (builder("swarm-test-ca", _name("swarm-test-ca"), ca_key.public_key())
          .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
          .sign(ca_key, hashes.SHA256()))
    _write(directory / "ca", ca_key, ca)
    for cn in ["router", *clients]:
        key = ec.generate_private_key(ec.SECP256R1())
        b = (builder(cn, ca.subject, key.public_key())
             .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
             .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                   ExtendedKeyUsageOID.CLIENT_AUTH]),
                            critical=False))
        if cn == "router":
            b = b.add_extension(x509.SubjectAlternativeName(
                [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
                critical=False)
        _write(directory / cn, key, b.sign(ca_key, hashes.SHA256()))


def test_tls(tmp_path, monkeypatch):
    make_pki(tmp_path / "tls", [])
    monkeypatch.chdir(tmp_path)  # the configs name tls/ca.pem etc. relative to the cwd
    port = free_tcp_port()
    router = Router("agents", CONFIGS / "router-tls.json5", f"tls/127.0.0.1:{port}", tmp_path)
    try:
        ep = f"tls/localhost:{port}"
        conf = zenoh_config("client", connect=[ep], config_file=CONFIGS / "client-tls.json5")
        with RelnavBus.open(conf) as a, RelnavBus.open(conf) as b:
            seen = Seen(b.subscribe_fixes("uav1"))
            until_delivered(a, lambda: fix("ugv1"), seen)
        # Without the swarm CA the client cannot verify the router: no session.
        with pytest.raises(BusError):
            RelnavBus.open(zenoh_config("client", connect=[ep]))
        assert router.stop() == 0
    finally:
        router.close()


def test_mtls_acl_by_certificate_common_name(tmp_path, monkeypatch, router_kind):
    """Given the generated mTLS ACL, ugv1's certificate cannot deliver a fix under ugv2 or a
    state as uav2, its own fix reaches uav1, and a session without a certificate cannot
    open."""
    out = tmp_path / "acl"
    generate(out, "--mtls")
    make_pki(tmp_path / "tls", ["ugv1", "uav1", OBSERVER])
    monkeypatch.chdir(tmp_path)
    port = free_tcp_port()
    router = Router(router_kind, out / "router-mtls.json5", f"tls/127.0.0.1:{port}", tmp_path)
    ep = f"tls/localhost:{port}"
    try:
        with client(out, OBSERVER, ep) as obs, client(out, "uav1", ep) as uav, \
                client(out, "ugv1", ep) as ugv:
            seen = Seen(obs.subscribe(swarm_keyexpr()))
            fixes = Seen(uav.subscribe_fixes("uav1"))
            until_delivered(ugv, lambda: fix("ugv1"), seen, fixes)
            cannot_deliver(ugv, fix("ugv2"), fix("ugv1"), fixes)
            cannot_deliver(ugv, state("uav2", "uav"), state("ugv1", "ugv"), seen)
            # uav1's certificate: its state goes through, a fix under its name does not.
            until_delivered(uav, lambda: state("uav1", "uav"), seen)
            cannot_deliver(uav, fix("uav1"), state("uav1", "uav"), seen)
        # TLS without a client certificate: the router refuses the session.
        with pytest.raises(BusError):
            RelnavBus.open(zenoh_config("client", connect=[ep],
                                        config_file=CONFIGS / "client-tls.json5"))
        assert router.stop() == 0 or router_kind == "zenohd"
    finally:
        router.close()
