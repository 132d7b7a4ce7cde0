"""Secure Zenoh configs of configs/zenoh/: user/password + ACL, TLS, mTLS + ACL by certificate.

The router runs as its own process (``python -m agents router``) from a scratch
directory holding the throw-away credentials and certificates these tests make.
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import sys
import time
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from swarm_relnav.bus import BusError, RelnavBus, state_key, zenoh_config
from tests.conftest import ChildProcess as Proc
from tests.conftest import free_tcp_port
from tests.test_wire import make_fix, make_state

pytestmark = pytest.mark.processes

CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "zenoh"
USERS = {"router": "router-pw", "ugv1": "ugv1-pw", "uav1": "uav1-pw", "radio1": "radio1-pw"}


def _name(cn: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _write(path: Path, key, cert) -> None:
    path.with_suffix(".key").write_bytes(key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption()))
    path.with_suffix(".pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))


def make_pki(directory: Path, clients: list[str]) -> None:
    """A one-day CA, a router certificate for localhost/127.0.0.1 and one client cert per CN."""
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
    leaves = [("router", "router", ExtendedKeyUsageOID.SERVER_AUTH)]
    leaves += [(f"client-{cn}", cn, ExtendedKeyUsageOID.CLIENT_AUTH) for cn in clients]
    for stem, cn, usage in leaves:
        key = ec.generate_private_key(ec.SECP256R1())
        b = (builder(cn, ca.subject, key.public_key())
             .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
             .add_extension(x509.ExtendedKeyUsage([usage, ExtendedKeyUsageOID.SERVER_AUTH,
                                                   ExtendedKeyUsageOID.CLIENT_AUTH]),
                            critical=False))
        if stem == "router":
            b = b.add_extension(x509.SubjectAlternativeName(
                [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
                critical=False)
        _write(directory / stem, key, b.sign(ca_key, hashes.SHA256()))


def start_router(config: str, workdir: Path, endpoint: str) -> Proc:
    router = Proc([sys.executable, "-m", "agents", "router", "--zenoh-config",
                   str(CONFIGS / config), "--listen", endpoint], cwd=workdir)
    assert "listening on" in router.line()
    return router


def open_client(config: str, endpoint: str, **inserts) -> RelnavBus:
    conf = zenoh_config("client", connect=[endpoint], config_file=CONFIGS / config)
    for key, value in inserts.items():
        conf.insert_json5(key.replace("__", "/"), json.dumps(value))
    return RelnavBus.open(conf)


def publish_for(bus: RelnavBus, msgs: list, duration_s: float = 0.6) -> None:
    """Publish ``msgs`` repeatedly (fresh seq each round) so a slow route cannot hide a denial."""
    deadline = time.monotonic() + duration_s
    seq = 0
    while time.monotonic() < deadline:
        for m in msgs:
            bus.publish(type(m)(**{**m.__dict__, "seq": seq}))
        seq += 1
        time.sleep(0.05)


def received_sources(sub, timeout_s: float = 0.5) -> set[tuple[str, str]]:
    time.sleep(timeout_s)
    return {(r.msg.kind, r.msg.src) if hasattr(r.msg, "kind") else ("state", r.msg.src)
            for r in sub.drain() if r.msg is not None}


def laser_fix():
    return make_fix(src="ugv1", kind="laser", target="uav1")


def radio_fix():
    return make_fix(src="radio1", kind="radio", target="uav1", method=None)


def test_usrpwd_acl(tmp_path, monkeypatch):
    (tmp_path / "zenoh-users.txt").write_text("".join(f"{u}:{p}\n" for u, p in USERS.items()))
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"

    def as_user(user: str, password: str | None = None) -> RelnavBus:
        return open_client("client-secure.json5", ep, transport__auth__usrpwd={
            "user": user, "password": password or USERS[user]})

    with start_router("router-secure.json5", tmp_path, ep) as router:
        uav = as_user("uav1")
        try:
            sub = uav.subscribe_fixes("uav1")
            states = uav.subscribe(state_key("uav1"), state_key("ugv1"))
            watcher = uav.watch_alive()
            # No credentials, or a wrong password: the router refuses the session.
            with pytest.raises(BusError):
                open_client("client.json5", ep)
            with pytest.raises(BusError):
                as_user("ugv1", "guess")
            # Wrong role: uav1 and radio1 may not put laser fixes; uav1 may put its state.
            with as_user("uav1") as intruder:
                publish_for(intruder, [laser_fix(), radio_fix(), make_state(src="uav1")])
            with as_user("radio1") as radio:
                publish_for(radio, [laser_fix()])
            assert received_sources(sub) == set()
            assert {r.msg.src for r in states.drain()} == {"uav1"}
            # Right roles.
            with as_user("ugv1") as ugv, as_user("radio1") as radio:
                ugv.declare_alive("ugv", "ugv1")
                publish_for(ugv, [laser_fix(), make_state(src="ugv1")])
                publish_for(radio, [radio_fix()], 0.3)
                assert received_sources(sub) == {("laser", "ugv1"), ("radio", "radio1")}
                assert {r.msg.src for r in states.drain()} == {"ugv1"}
                ev = watcher.get(timeout=5)
                assert ev is not None and (ev.event, ev.agent_id) == ("join", "ugv1")
        finally:
            uav.close()
        assert router.stop() == 0


def test_tls(tmp_path, monkeypatch):
    make_pki(tmp_path / "tls", [])
    monkeypatch.chdir(tmp_path)  # the configs name tls/ca.pem etc. relative to the cwd
    port = free_tcp_port()
    with start_router("router-tls.json5", tmp_path, f"tls/127.0.0.1:{port}") as router:
        ep = f"tls/localhost:{port}"
        with open_client("client-tls.json5", ep) as a, open_client("client-tls.json5", ep) as b:
            sub = b.subscribe_fixes("uav1")
            publish_for(a, [laser_fix()], 0.5)
            assert received_sources(sub) == {("laser", "ugv1")}
        # Without the swarm CA the client cannot verify the router: no session.
        with pytest.raises(BusError):
            RelnavBus.open(zenoh_config("client", connect=[ep]))
        assert router.stop() == 0


def test_mtls_acl_by_common_name(tmp_path, monkeypatch):
    make_pki(tmp_path / "tls", ["ugv1", "uav1"])
    monkeypatch.chdir(tmp_path)
    port = free_tcp_port()

    def as_cn(cn: str) -> RelnavBus:
        return open_client("client-mtls.json5", f"tls/localhost:{port}",
                           transport__link__tls__connect_certificate=f"tls/client-{cn}.pem",
                           transport__link__tls__connect_private_key=f"tls/client-{cn}.key")

    with start_router("router-mtls.json5", tmp_path, f"tls/127.0.0.1:{port}") as router:
        with as_cn("uav1") as uav:
            sub = uav.subscribe_fixes("uav1")
            with as_cn("uav1") as intruder:
                publish_for(intruder, [laser_fix()])
            assert received_sources(sub) == set()
            with as_cn("ugv1") as ugv:
                publish_for(ugv, [laser_fix()], 0.5)
                assert received_sources(sub) == {("laser", "ugv1")}
            # TLS without a client certificate: the router refuses the session.
            with pytest.raises(BusError):
                open_client("client-tls.json5", f"tls/localhost:{port}")
        assert router.stop() == 0


def test_secure_configs_load():
    for f in sorted(CONFIGS.glob("*.json5")):
        conf = zenoh_config(config_file=f)
        assert json.loads(conf.get_json("scouting/multicast/enabled")) is False, f.name
    acl = json.loads(zenoh_config(config_file=CONFIGS / "router-secure.json5")
                     .get_json("access_control"))
    assert acl["enabled"] and acl["default_permission"] == "deny"
    laser = next(r for r in acl["rules"] if r["id"] == "laser_fix_put")
    assert laser["key_exprs"] == ["relnav/*/fix/laser/**"] and laser["permission"] == "allow"
    policy = next(p for p in acl["policies"] if "laser_fix_put" in p["rules"])
    ugvs = next(s for s in acl["subjects"] if s["id"] == policy["subjects"][0])
    assert all(u.startswith("ugv") for u in ugvs["usernames"])
