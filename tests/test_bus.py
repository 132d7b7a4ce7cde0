"""Bus in one process: real Zenoh peer sessions on explicit loopback endpoints."""

from __future__ import annotations

import base64
import json
import time

import msgpack
import numpy as np
import pytest
import zenoh

from agents.commands.echo import json_line
from swarm_relnav.bus import (
    CONNECT_RETRY,
    ENCODING,
    DropOldestQueue,
    KeyMismatchError,
    KeySpaceError,
    ParsedKey,
    Received,
    RelnavBus,
    SeqTracker,
    alive_key,
    epoch_key,
    fix_key,
    fix_subscription_keys,
    health_key,
    health_subscription_key,
    key_of,
    parse_key,
    probe_key,
    probe_subscription_key,
    scan_key,
    state_key,
    state_subscription_key,
    topic_of,
    zenoh_config,
)
from swarm_relnav.errors import ConfigError
from swarm_relnav.wire import MalformedError, RelativeFix, encode, to_dict
from tests.conftest import free_tcp_port, wait_until
from tests.test_wire import make_fix, make_health, make_scan, make_state


def wait_matched(session: zenoh.Session, key: str) -> None:
    """Until a subscriber somewhere matches ``key`` (so nothing published is lost to startup)."""
    pub = session.declare_publisher(key)
    try:
        wait_until(lambda: pub.matching_status.matching, 5.0, "pub.matching_status.matching")
    finally:
        pub.undeclare()


# --- keys -------------------------------------------------------------------------

def test_key_builders_follow_design():
    assert fix_key("laser", "ugv1", "uav1") == "relnav/default/fix/laser/ugv1/uav1"
    radio = fix_key("radio", "anchors_a", "unknown", "mars")
    assert radio == "relnav/mars/fix/radio/anchors_a/unknown"
    assert state_key("uav1") == "relnav/default/state/uav1"
    assert scan_key("ugv1") == "relnav/default/scan/ugv1"
    assert health_key("beacon1") == "relnav/default/health/beacon1"
    assert alive_key("uav", "uav1") == "relnav/default/alive/uav/uav1"
    assert fix_subscription_keys("uav1") == ("relnav/default/fix/*/*/uav1",
                                             "relnav/default/fix/*/*/unknown")
    assert state_subscription_key("s") == "relnav/s/state/*"
    assert health_subscription_key() == "relnav/default/health/*"
    assert epoch_key("s") == "relnav/s/epoch"
    assert probe_key("s0") == "relnav/default/probe/s0"
    assert probe_subscription_key("s") == "relnav/s/probe/*"


@pytest.mark.parametrize("key, parsed", [
    ("relnav/default/fix/laser/ugv1/uav1",
     ParsedKey("default", "fix", "ugv1", kind="laser", target="uav1")),
    ("relnav/s1/state/uav-2", ParsedKey("s1", "state", "uav-2")),
    ("relnav/default/alive/ugv/ugv1", ParsedKey("default", "alive", "ugv1", role="ugv")),
])
def test_parse_key(key, parsed):
    assert parse_key(key) == parsed


@pytest.mark.parametrize("bad", ["relnav/default/fix/laser/ugv1", "other/default/state/a",
                                 "relnav/default/state/a/b", "relnav/default/fix/LASER/u/v",
                                 "relnav/de fault/state/a", "relnav/default/telemetry/a"])
def test_parse_key_rejects(bad):
    with pytest.raises(KeySpaceError):
        parse_key(bad)


@pytest.mark.parametrize("call", [lambda: fix_key("laser", "ugv/1", "uav1"),
                                  lambda: fix_key("Laser", "ugv1", "uav1"),
                                  lambda: state_key("*"), lambda: alive_key("uav", "**"),
                                  lambda: state_key("a", swarm=""), lambda: epoch_key("a/b"),
                                  lambda: probe_key("*"), lambda: key_of(make_state(), "x*")])
def test_key_builders_reject_bad_parts(call):
    with pytest.raises(KeySpaceError):
        call()


def test_key_of_every_message():
    assert key_of(make_fix()) == "relnav/default/fix/laser/ugv1/uav1"
    assert key_of(make_state(), "x") == "relnav/x/state/uav1"
    assert key_of(make_scan()) == "relnav/default/scan/ugv1"
    assert key_of(make_health()) == "relnav/default/health/beacon1"
    assert topic_of(make_fix(kind="radio", src="a1", target="unknown")) == "fix/radio/a1/unknown"
    with pytest.raises(TypeError):
        key_of(to_dict(make_state()))


# --- config -----------------------------------------------------------------------

def test_config_multicast_off_unless_asked(tmp_path):
    assert json.loads(zenoh_config().get_json("scouting/multicast/enabled")) is False
    assert json.loads(zenoh_config(multicast=True).get_json("scouting/multicast/enabled"))
    f = tmp_path / "z.json5"
    f.write_text('{mode: "client", scouting: {multicast: {enabled: true}}, '
                 'connect: {endpoints: ["tcp/127.0.0.1:7447"]}}')
    conf = zenoh_config(config_file=f)
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is True
    assert json.loads(conf.get_json("mode")) == "client"
    conf = zenoh_config("peer", connect=["tcp/127.0.0.1:9"], config_file=f)
    assert json.loads(conf.get_json("mode")) == "peer"
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:9"]


def test_a_lost_endpoint_is_retried_at_least_once_a_second_unless_the_file_says(tmp_path):
    retry = json.loads(zenoh_config("client", connect=["tcp/127.0.0.1:9"]).get_json(
        "connect/retry"))
    assert retry == CONNECT_RETRY and retry["period_max_ms"] <= 1000
    f = tmp_path / "z.json5"
    f.write_text('{connect: {retry: {period_init_ms: 2000, period_max_ms: 8000, '
                 'period_increase_factor: 2}}}')
    assert json.loads(zenoh_config(config_file=f).get_json("connect/retry"))[
        "period_max_ms"] == 8000


@pytest.mark.parametrize("kw, needle", [
    ({"mode": "server"}, "--mode"),
    ({"connect": ["127.0.0.1:7447"]}, "--connect"),
    ({"listen": ["tcp/ 1"]}, "--listen"),
    ({"config_file": "/nonexistent/z.json5"}, "/nonexistent/z.json5"),
])
def test_config_errors_name_the_option(kw, needle):
    with pytest.raises(ConfigError, match=needle):
        zenoh_config(**kw)


def test_config_error_names_bad_file(tmp_path):
    f = tmp_path / "bad.json5"
    f.write_text("{mode: ")
    with pytest.raises(ConfigError, match="bad.json5"):
        zenoh_config(config_file=f)


# --- queue and sequence bookkeeping -------------------------------------------------

def test_drop_oldest_queue():
    q = DropOldestQueue(2)
    for i in range(5):
        q.put(i)
    assert q.dropped == 3 and q.drain() == [3, 4]
    t0 = time.monotonic()
    assert q.get(timeout=0.05) is None and time.monotonic() - t0 >= 0.05


def test_seq_tracker_statuses():
    s = SeqTracker()
    got = [s.update("a", "k", n) for n in (5, 6, 9, 9, 7, 0, 1)]
    assert got == [("first", 0), ("ok", 0), ("gap", 2), ("duplicate", 0), ("out_of_order", 0),
                   ("restart", 0), ("ok", 0)]
    assert (s.lost, s.duplicates, s.out_of_order, s.restarts) == (2, 1, 1, 1)
    assert s.update("b", "k", 3) == ("first", 0)
    assert s.update("a", "k2", 3) == ("first", 0)


# --- live sessions ------------------------------------------------------------------

def test_peer_to_peer_fix(peer_buses):
    a, b = peer_buses
    sub = b.subscribe_fixes("uav1")
    key = fix_key("laser", "ugv1", "uav1")
    wait_matched(a.session, key)
    fix = make_fix(seq=7)
    sent = a.publish_fix(fix)
    assert sent.seq == 0 and key_of(sent) == key
    rec = sub.get(timeout=5)
    assert rec is not None and rec.error is None
    assert rec.key == key and rec.msg == sent and rec.seq_status == "first"
    assert a.counters().published == 1 and b.counters().delivered == 1


def test_wait_matched_on_the_bus_is_false_until_a_subscriber_matches(peer_buses):
    """Given no subscriber for a UAV's fixes, wait_matched gives up after its timeout; once
    the UAV subscribes it returns True, and the next publish reaches that subscriber."""
    a, b = peer_buses
    fix = make_fix()
    t0 = time.monotonic()
    assert not a.wait_matched(fix, 0.1) and time.monotonic() - t0 >= 0.1
    sub = b.subscribe_fixes(fix.target)
    assert a.wait_matched(fix, 10.0)
    a.publish_fix(fix)
    rec = sub.get(timeout=5)
    assert rec is not None and rec.msg.seq == 0


def test_uav_gets_own_and_unknown_fixes_only(peer_buses):
    a, b = peer_buses
    sub = b.subscribe_fixes("uav1")
    for target in ("uav1", "unknown"):
        wait_matched(a.session, fix_key("radio", "anchors1", target))
    fixes = [make_fix(src="anchors1", kind="radio", target=t, seq=i)
             for i, t in enumerate(["uav2", "uav1", "unknown", "uav3"])]
    for f in fixes:
        a.publish_fix(f)
    wait_until(lambda: sub.delivered >= 2, 5.0, "sub.delivered >= 2")
    time.sleep(0.2)                   # not a synchronisation: time for a third to arrive
    assert sorted(r.msg.target for r in sub.drain()) == ["uav1", "unknown"]


def test_all_message_types_qos_and_encoding(peer_buses):
    a, b = peer_buses
    samples = []
    raw = b.session.declare_subscriber("relnav/**", samples.append)
    try:
        sub = b.subscribe("relnav/default/**")
        msgs = [make_fix(), make_state(), make_scan(), make_health()]
        for m in msgs:
            wait_matched(a.session, key_of(m))
        sent = [a.publish_fix(msgs[0]), a.publish_state(msgs[1]), a.publish_scan(msgs[2]),
                a.publish_health(msgs[3])]
        assert [key_of(m) for m in sent] == [key_of(m) for m in msgs]
        wait_until(lambda: len(samples) == 4 and sub.delivered == 4, 5.0,
                   "len(samples) == 4 and sub.delivered == 4")
    finally:
        raw.undeclare()
    got = {type(r.msg): r.msg for r in sub.drain()}
    assert [got[type(m)] for m in msgs] == sent
    assert all(m.seq == 0 for m in sent)
    by_key = {str(s.key_expr): s for s in samples}
    assert all(str(s.encoding) == ENCODING for s in samples)
    fix_s, scan_s = by_key[key_of(msgs[0])], by_key[key_of(msgs[2])]
    assert fix_s.priority == zenoh.Priority.REAL_TIME and fix_s.express
    assert fix_s.congestion_control == zenoh.CongestionControl.BLOCK
    assert scan_s.priority == zenoh.Priority.BACKGROUND
    assert scan_s.congestion_control == zenoh.CongestionControl.DROP
    assert by_key[key_of(msgs[1])].congestion_control == zenoh.CongestionControl.DROP


def test_publish_helpers_check_type(peer_buses):
    a, _ = peer_buses
    with pytest.raises(TypeError):
        a.publish_fix(make_state())


def test_publish_numbers_each_key_from_zero(peer_buses):
    a, b = peer_buses
    sub = b.subscribe("relnav/default/**")
    for m in (make_state(), make_health(), make_state(src="uav2")):
        wait_matched(a.session, key_of(m))
    sent = [a.publish_state(make_state(seq=9)), a.publish_health(make_health(seq=9)),
            a.publish_state(make_state(seq=9)), a.publish_state(make_state(src="uav2", seq=9)),
            a.publish_state(make_state(seq=0))]
    assert [m.seq for m in sent] == [0, 0, 1, 0, 2]
    wait_until(lambda: sub.delivered == 5, 5.0, "sub.delivered == 5")
    assert all(r.seq_status in ("first", "ok") for r in sub.drain())
    assert b.counters().lost == 0


def test_sequence_gaps_duplicates_and_reorder_are_counted(peer_buses):
    # A sender that numbers its own messages (a raw Zenoh peer) skips, repeats and reorders.
    a, b = peer_buses
    sub = b.subscribe(state_key("uav1"))
    wait_matched(a.session, state_key("uav1"))
    for seq in (0, 1, 4, 4, 2, 5):
        a.session.put(state_key("uav1"), encode(make_state(seq=seq)))
    wait_until(lambda: sub.delivered == 6, 5.0, "sub.delivered == 6")
    assert [(r.seq_status, r.lost) for r in sub.drain()] == [
        ("first", 0), ("ok", 0), ("gap", 2), ("duplicate", 0), ("out_of_order", 0), ("ok", 0)]
    c = b.counters()
    assert (c.lost, c.duplicates, c.out_of_order, c.dropped) == (2, 1, 1, 2)


def test_decode_errors_and_key_mismatch_become_records(peer_buses):
    a, b = peer_buses
    sub = b.subscribe_fixes("uav1")
    key = fix_key("laser", "ugv1", "uav1")
    wait_matched(a.session, key)
    a.session.put(key, b"\x93\x01\x02")
    a.session.put(key, encode(make_fix(target="uav7")))
    d = to_dict(make_fix())
    d["v"] = 2
    a.session.put(key, msgpack.packb(d))
    a.session.put(key, encode(make_state()))
    wait_until(lambda: sub.decode_errors == 4, 5.0, "sub.decode_errors == 4")
    recs = sub.drain()
    assert [type(r.error).__name__ for r in recs] == [
        "MalformedError", "KeyMismatchError", "VersionError", "MessageTypeError"]
    assert all(r.msg is None and r.seq_status == "error" and r.key == key for r in recs)
    assert isinstance(recs[0].error, MalformedError) and isinstance(recs[1].error, KeyMismatchError)
    assert b.counters().metrics() == {"published": 0, "delivered": 0, "dropped": 0,
                                      "decode_errors": 4}


def test_full_queue_drops_oldest_and_counts(peer_buses):
    a, b = peer_buses
    sub = b.subscribe(scan_key("ugv1"), maxlen=3)
    wait_matched(a.session, scan_key("ugv1"))
    for _ in range(10):
        a.publish_health(make_health(src="ugv1"))  # other key: not delivered here
        a.publish(make_scan())
    wait_until(lambda: sub.delivered == 10, 5.0, "sub.delivered == 10")
    assert [r.msg.seq for r in sub.drain()] == [7, 8, 9]
    assert sub.dropped == 7 and b.counters().queue_dropped == 7


def test_pull_bus_decodes_on_drain_and_batch_bus_holds_puts_until_flush():
    port = free_tcp_port()
    a = RelnavBus.open(zenoh_config("peer", listen=[f"tcp/127.0.0.1:{port}"]), batch=True)
    b = RelnavBus.open(zenoh_config("peer", connect=[f"tcp/127.0.0.1:{port}"],
                                    listen=[f"tcp/127.0.0.1:{free_tcp_port()}"]), pull=True)
    samples = []
    raw = b.session.declare_subscriber("relnav/**", samples.append)
    try:
        sub = b.subscribe(state_key("uav1"), maxlen=3)
        wait_matched(a.session, state_key("uav1"))
        a.publish_state(make_state())
        assert sub.get(timeout=0.2) is None           # held until flushed
        assert a.flush() == 1
        rec = sub.get(timeout=5)
        assert rec is not None and (rec.msg.seq, rec.seq_status) == (0, "first")
        assert sub.get(timeout=0.01) is None
        for _ in range(1, 6):
            a.publish_state(make_state())
        assert a.flush() == 5 and a.flush() == 0
        wait_until(lambda: len(samples) == 6, 5.0, "len(samples) == 6")
        time.sleep(0.2)               # not a synchronisation: time for a seventh to arrive
        assert sub.delivered == 1                     # decoded only when drained
        assert not any(s.express for s in samples)
        # The ring channel kept the newest three; the two it dropped are a gap.
        assert [(r.msg.seq, r.seq_status, r.lost) for r in sub.drain()] == [
            (3, "gap", 2), (4, "ok", 0), (5, "ok", 0)]
        assert b.counters().dropped == 2
    finally:
        raw.undeclare()
        b.close()
        a.close()


def test_late_subscriber_starts_clean(peer_buses):
    a, b = peer_buses
    for _ in range(5):
        a.publish_state(make_state())
    sub = b.subscribe(state_key("uav1"))
    wait_matched(a.session, state_key("uav1"))
    a.publish_state(make_state())
    a.publish_state(make_state())
    wait_until(lambda: sub.delivered == 2, 5.0, "sub.delivered == 2")
    assert [(r.msg.seq, r.seq_status, r.lost) for r in sub.drain()] == [
        (5, "first", 0), (6, "ok", 0)]
    assert b.counters().lost == 0


def test_liveliness_join_initial_get_and_leave(peer_buses):
    a, b = peer_buses
    a.declare_alive("ugv", "ugv1")
    watcher = b.watch_alive()
    ev = watcher.get(timeout=5)  # token existed before the watcher: found by the initial get
    assert ev is not None and (ev.event, ev.role, ev.agent_id) == ("join", "ugv", "ugv1")
    a.declare_alive("uav", "uav1")
    ev = watcher.get(timeout=5)
    assert (ev.event, ev.agent_id) == ("join", "uav1")
    assert watcher.alive() == {("ugv", "ugv1"), ("uav", "uav1")}
    a.close()
    left = {watcher.get(timeout=5).agent_id, watcher.get(timeout=5).agent_id}
    assert left == {"ugv1", "uav1"} and watcher.alive() == set()
    assert watcher.get(timeout=0.2) is None


def test_role_filtered_watcher(peer_buses):
    a, b = peer_buses
    watcher = b.watch_alive("uav")
    a.declare_alive("ugv", "ugv1")
    a.declare_alive("uav", "uav2")
    ev = watcher.get(timeout=5)
    assert (ev.role, ev.agent_id) == ("uav", "uav2")
    assert watcher.get(timeout=0.3) is None


def test_receive_clock_is_the_bus_clock():
    port = free_tcp_port()
    conf = zenoh_config("peer", listen=[f"tcp/127.0.0.1:{port}"])
    with RelnavBus.open(conf, clock=lambda: 42.0) as bus:
        sub = bus.subscribe_fixes("uav1")
        wait_matched(bus.session, key_of(make_fix()))
        bus.publish_fix(make_fix())
        rec = sub.get(timeout=5)
    assert rec.t_rx == 42.0 and isinstance(rec.msg, RelativeFix)


def test_drain_all_empties_every_subscription(peer_buses):
    a, b = peer_buses
    fixes, states = b.subscribe_fixes("uav1"), b.subscribe(state_key("uav1"))
    for m in (make_fix(), make_state()):
        wait_matched(a.session, key_of(m))
    a.publish_fix(make_fix())
    a.publish_state(make_state())
    wait_until(lambda: fixes.delivered == 1 and states.delivered == 1, 5.0,
               "fixes.delivered == 1 and states.delivered == 1")
    assert sorted(type(r.msg).__name__ for r in b.drain_all()) == ["NavState", "RelativeFix"]
    assert b.drain_all() == [] and fixes.drain() == [] and states.drain() == []


def test_link_probes_hear_the_other_sessions_only(peer_buses):
    a, b = peer_buses
    pa, pb = a.probe("pa"), b.probe("pb")
    wait_matched(a.session, probe_key("pa"))

    def heard_both():
        pa.send()
        pb.send()
        return pa.heard() == {"pb"} and pb.heard() == {"pa"}
    wait_until(heard_both, 5.0, "heard_both")
    pa.close()
    pa.close()


def test_subscription_matches_its_key_expressions(peer_buses):
    _, b = peer_buses
    sub = b.subscribe_fixes("uav1")
    assert sub.matches(fix_key("laser", "ugv1", "uav1"))
    assert sub.matches(fix_key("radio", "a", "unknown"))
    assert not sub.matches(fix_key("laser", "ugv1", "uav2"))
    assert not sub.matches(state_key("uav1"))


def test_bad_keyexpr_and_swarm():
    with pytest.raises(KeySpaceError):
        RelnavBus(None, swarm="a/b")
    port = free_tcp_port()
    with RelnavBus.open(zenoh_config("peer", listen=[f"tcp/127.0.0.1:{port}"])) as bus:
        with pytest.raises(KeySpaceError, match="a//b"):
            bus.subscribe("a//b")


def test_cov_arrays_survive_transport(peer_buses):
    a, b = peer_buses
    sub = b.subscribe_fixes("uav1")
    wait_matched(a.session, key_of(make_fix()))
    cov = np.array([[0.04, 0.01, 0.0], [0.01, 0.05, 0.002], [0.0, 0.002, 0.09]])
    a.publish_fix(make_fix(cov_n=cov))
    rec = sub.get(timeout=5)
    assert rec.msg.cov_n.tobytes() == cov.tobytes()


def test_echo_json_lines():
    scan = make_scan()
    d = json.loads(json_line(Received("relnav/default/scan/ugv1", scan, None, 0.0)))
    assert list(d)[:3] == ["key", "v", "type"]
    assert base64.b64decode(d["ranges_mm"]) == scan.ranges_mm
    assert d["seq"] == 2**64 - 1 and d["theta1_rad"] == scan.theta1_rad
    err = json.loads(json_line(Received("relnav/x/fix/a/b/c", None, MalformedError("bad"), 0.0)))
    assert err == {"error": "MalformedError: bad", "key": "relnav/x/fix/a/b/c"}
