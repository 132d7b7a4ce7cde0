"""`swarm-relnav acl`: the access control generated from a scenario's roster, and its files.

What the rules allow is read here with Zenoh's own key-expression inclusion (a
rule allows a message whose key its key expression includes); that a router
enforces them is tests/test_security.py's part.
"""

from __future__ import annotations

import itertools
import json
import stat
from pathlib import Path

import pytest
import zenoh

from agents.acl import OBSERVER, ROUTER, FixSource, roster
from agents.cli import main as cli_main
from agents.realtime import epoch_key
from agents.scenario import load_scenario
from swarm_relnav.bus import (
    alive_key,
    alive_subscription_key,
    fix_key,
    fix_subscription_keys,
    health_key,
    scan_key,
    state_key,
    swarm_keyexpr,
    zenoh_config,
)
from swarm_relnav.errors import ConfigError
from swarm_relnav.radio import anchor_set_id

CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "zenoh"


def acl_of(capsys, *args: str) -> dict:
    assert cli_main(["acl", *args]) == 0
    return json.loads(zenoh.Config.from_json5(capsys.readouterr().out).get_json("access_control"))


def allowed(acl: dict, subject: str, message: str, flow: str, key: str) -> bool:
    """Zenoh's decision for a session of ``subject`` under default deny."""
    rules = {r["id"]: r for r in acl["rules"]}
    ids = [r for p in acl["policies"] if subject in p["subjects"] for r in p["rules"]]
    return any(message in rules[r]["messages"] and flow in rules[r]["flows"]
               and any(zenoh.KeyExpr(k).includes(zenoh.KeyExpr(key))
                       for k in rules[r]["key_exprs"]) for r in ids)


def aset_of(name: str) -> str:
    sc = load_scenario(name)
    (anchors,) = sc.radio.schedule.build().anchor_sets()
    return anchor_set_id(anchors)


@pytest.mark.parametrize(("flags", "shipped"), [
    ([], "router-secure.json5"), (["--print", "client"], "client-secure.json5"),
    (["--mtls"], "router-mtls.json5"), (["--mtls", "--print", "client"], "client-mtls.json5")])
def test_shipped_configs_are_the_command_output_for_swarm_large(capsys, flags, shipped):
    assert cli_main(["acl", "swarm_large", *flags]) == 0
    assert capsys.readouterr().out == (CONFIGS / shipped).read_text(), (
        f"configs/zenoh/{shipped} is stale: python -m agents acl swarm_large {' '.join(flags)} "
        f"> configs/zenoh/{shipped}")


def test_each_identity_may_put_and_declare_tokens_only_under_its_own_id(capsys):
    aset = aset_of("swarm_large")
    acl = acl_of(capsys, "swarm_large")
    assert acl["enabled"] and acl["default_permission"] == "deny"

    def put(who, key):
        return allowed(acl, who, "put", "ingress", key)

    def token(who, key):
        return allowed(acl, who, "liveliness_token", "ingress", key)

    assert put("ugv1", fix_key("laser", "ugv1", "uav2")) and put("ugv1", scan_key("ugv1"))
    assert put("ugv1", fix_key("laser", "ugv1", "unknown"))
    assert not put("ugv1", fix_key("laser", "ugv2", "uav1"))
    assert not put("ugv1", fix_key("radio", "ugv1", "uav1"))
    assert not put("ugv1", fix_key("radio", aset, "uav1"))
    assert not put("ugv1", state_key("uav2")) and not put("ugv1", health_key("ugv2"))
    assert not put("ugv1", scan_key("ugv2"))
    assert token("ugv1", alive_key("ugv", "ugv1"))
    assert not token("ugv1", alive_key("ugv", "ugv2"))
    assert not token("ugv1", alive_key("uav", "ugv1"))
    assert not token("ugv1", alive_key("radio", aset))
    assert put("beacon1", fix_key("radio", aset, "uav3")) and token("beacon1",
                                                                     alive_key("radio", aset))
    assert not put("beacon2", fix_key("radio", aset, "uav3"))
    assert not token("beacon2", alive_key("radio", aset))
    assert not put("uav1", fix_key("laser", "uav1", "uav1"))
    members = load_scenario("swarm_large").agent_ids
    roles = {i.id: i.role for i in roster(load_scenario("swarm_large"))}
    for a, b in itertools.permutations(members, 2):
        assert put(a, state_key(a)) and put(a, health_key(a)) and token(a, alive_key(roles[a], a))
        assert not put(a, state_key(b)) and not put(a, health_key(b))
        assert not put(a, fix_key("laser", b, "uav1")) and not token(a, alive_key(roles[b], b))
        assert not put(a, swarm_keyexpr())
    for message in ("put", "delete", "liveliness_token", "declare_queryable", "reply"):
        assert not allowed(acl, OBSERVER, message, "ingress", state_key(OBSERVER))
    assert not put(OBSERVER, fix_key("laser", OBSERVER, "uav1"))


def test_each_role_receives_what_it_needs(capsys):
    acl = acl_of(capsys, "swarm_large")

    def gets(who, key):
        return allowed(acl, who, "put", "egress", key)

    assert all(gets("uav1", k.replace("*/*", "laser/ugv3")) for k in fix_subscription_keys("uav1"))
    assert gets("uav1", fix_key("radio", aset_of("swarm_large"), "uav1"))
    assert gets("uav1", health_key("beacon1"))
    assert not gets("uav1", fix_key("laser", "ugv3", "uav2"))
    assert not gets("uav1", state_key("uav2"))
    assert gets("ugv1", state_key("uav5")) and not gets("ugv1", fix_key("laser", "ugv2", "uav1"))
    assert gets("beacon1", state_key("uav5")) and not gets("beacon2", state_key("uav5"))
    assert gets(OBSERVER, fix_key("laser", "ugv2", "uav1")) and gets(OBSERVER, scan_key("ugv4"))
    for who in ("uav1", OBSERVER):
        assert allowed(acl, who, "declare_liveliness_subscriber", "ingress",
                       alive_subscription_key())
        assert allowed(acl, who, "liveliness_token", "egress", alive_key("ugv", "ugv1"))
    assert not allowed(acl, "ugv1", "liveliness_token", "egress", alive_key("uav", "uav1"))
    # Subscriber declarations carry no data: any under relnav/**, so echo's default works.
    assert allowed(acl, OBSERVER, "declare_subscriber", "ingress", "relnav/**")
    assert allowed(acl, "ugv1", "declare_subscriber", "egress", "relnav/**")
    # The agents agree on the swarm epoch through the router; the observer does not serve it.
    for message in ("declare_queryable", "query", "reply"):
        assert allowed(acl, "uav1", message, "ingress", epoch_key("default"))
        assert not allowed(acl, OBSERVER, message, "ingress", epoch_key("default"))
    assert allowed(acl, ROUTER, "put", "ingress", fix_key("laser", "ugv2", "uav1"))


def test_subjects_match_user_names_or_certificate_common_names(capsys):
    for flags, field in (([], "usernames"), (["--mtls"], "cert_common_names")):
        acl = acl_of(capsys, "swarm_large", *flags)
        ids = [i.id for i in roster(load_scenario("swarm_large"))]
        subjects = [{k: v for k, v in s.items() if v is not None} for s in acl["subjects"]]
        assert subjects == [{"id": i, field: [i]} for i in ids]
        assert [p["subjects"] for p in acl["policies"]] == [[i] for i in ids]


def test_a_third_party_source_gets_its_own_identity(capsys):
    acl = acl_of(capsys, "leapfrog_fallback", "--source", "cam1:camera", "--source", "ts1:tstation")
    assert allowed(acl, "cam1", "put", "ingress", fix_key("camera", "cam1", "uav2"))
    assert allowed(acl, "cam1", "liveliness_token", "ingress", alive_key("camera", "cam1"))
    assert allowed(acl, "cam1", "put", "egress", state_key("uav2"))
    assert not allowed(acl, "cam1", "put", "ingress", fix_key("tstation", "ts1", "uav2"))
    assert not allowed(acl, "ts1", "put", "ingress", fix_key("camera", "cam1", "uav2"))
    aset = aset_of("leapfrog_fallback")
    assert allowed(acl, "beacon1", "put", "ingress", fix_key("radio", aset, "uav2"))


def test_out_writes_random_passwords_readable_by_the_owner_only(tmp_path, capsys):
    out = tmp_path / "acl"
    assert cli_main(["acl", "swarm_large", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    users = dict(line.split(":", 1) for line in (out / "zenoh-users.txt").read_text().splitlines())
    ids = [i.id for i in roster(load_scenario("swarm_large"))]
    assert list(users) == ids and len(set(users.values())) == len(ids)
    assert all(len(pw) >= 32 and pw not in printed for pw in users.values())
    router = zenoh_config(config_file=out / "router-secure.json5")
    auth = json.loads(router.get_json("transport/auth/usrpwd"))
    assert auth["dictionary_file"] == str((out / "zenoh-users.txt").resolve())
    assert auth["password"] == users[ROUTER]
    for i in ids:
        if i == ROUTER:
            continue
        conf = zenoh_config(config_file=out / f"client-{i}.json5")
        assert json.loads(conf.get_json("mode")) == "client"
        auth = json.loads(conf.get_json("transport/auth/usrpwd"))
        assert (auth["user"], auth["password"]) == (i, users[i])
    for f in out.iterdir():
        assert stat.S_IMODE(f.stat().st_mode) == 0o600, f.name
    again = tmp_path / "again"
    assert cli_main(["acl", "swarm_large", "--out", str(again)]) == 0
    assert (again / "zenoh-users.txt").read_text() != (out / "zenoh-users.txt").read_text()


def test_out_with_mtls_writes_no_secret(tmp_path, capsys):
    out = tmp_path / "acl"
    assert cli_main(["acl", "swarm_large", "--mtls", "--out", str(out)]) == 0
    assert not (out / "zenoh-users.txt").exists()
    conf = zenoh_config(config_file=out / "client-ugv1.json5")
    tls = json.loads(conf.get_json("transport/link/tls"))
    assert (tls["connect_certificate"], tls["connect_private_key"]) == ("tls/ugv1.pem",
                                                                         "tls/ugv1.key")
    assert json.loads(conf.get_json("mode")) == "client"


@pytest.mark.parametrize(("args", "message"), [
    (["--source", "cam1"], "--source: 'cam1' is not ID:KIND"),
    (["--source", "cam1:Camera"], "--source: 'cam1:Camera' is not ID:KIND"),
    (["--source", "ugv1:camera"], "--source: id 'ugv1' is already an identity"),
    (["--source", "observer:camera"], "--source: id 'observer' is already an identity"),
    (["--mtls", "--print", "users"], "--print users: with --mtls"),
])
def test_bad_command_lines_give_one_line_errors(capsys, args, message):
    assert cli_main(["acl", "swarm_large", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"swarm-relnav acl: error: {message}") and err.count("\n") == 1


def test_out_never_replaces_a_set_unasked_nor_writes_through_a_link(tmp_path, capsys):
    out = tmp_path / "acl"
    assert cli_main(["acl", "swarm_large", "--out", str(out)]) == 0
    first = (out / "zenoh-users.txt").read_text()
    capsys.readouterr()
    assert cli_main(["acl", "swarm_large", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "is not empty" in err and err.count("\n") == 1
    assert (out / "zenoh-users.txt").read_text() == first
    # --force replaces the set, and the mTLS set leaves no user list of the old one behind
    assert cli_main(["acl", "swarm_large", "--mtls", "--out", str(out), "--force"]) == 0
    assert not (out / "zenoh-users.txt").exists() and (out / "router-mtls.json5").exists()
    # a file no acl --out wrote, or a link planted under a generated name: refused
    target = tmp_path / "elsewhere.txt"
    target.write_text("theirs")
    (out / "zenoh-users.txt").symlink_to(target)
    capsys.readouterr()
    assert cli_main(["acl", "swarm_large", "--out", str(out), "--force"]) == 2
    assert "which no acl --out wrote" in capsys.readouterr().err
    assert target.read_text() == "theirs"
    assert cli_main(["acl", "swarm_large", "--force"]) == 2
    assert "--force goes with --out" in capsys.readouterr().err


def test_out_that_cannot_be_created_is_named(capsys):
    assert cli_main(["acl", "swarm_large", "--out", "/proc/relnav-acl"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("swarm-relnav acl: error: --out: cannot create the folder "
                          "/proc/relnav-acl") and err.count("\n") == 1


def test_a_radio_source_may_not_take_an_anchor_set_id(capsys):
    sc = load_scenario("swarm_large")
    anchor_set = next(k.rsplit("/", 1)[1] for i in roster(sc) for k in i.tokens
                      if "/alive/radio/" in k)
    assert cli_main(["acl", "swarm_large", "--source", f"{anchor_set}:radio"]) == 2
    assert "would publish as the radio host's anchor set" in capsys.readouterr().err
    assert cli_main(["acl", "swarm_large", "--source", f"{anchor_set}:camera"]) == 0


def test_out_refuses_a_git_work_tree(tmp_path, capsys):
    (tmp_path / ".git").mkdir()
    assert cli_main(["acl", "swarm_large", "--out", str(tmp_path / "configs")]) == 2
    assert "inside the git work tree" in capsys.readouterr().err
    assert not (tmp_path / "configs").exists()


def test_an_agent_named_like_a_reserved_identity_is_an_error(tmp_path):
    text = (Path(__file__).resolve().parents[1] / "configs" / "scenarios" /
            "paper_circle.toml").read_text()
    path = tmp_path / "sc.toml"
    path.write_text(text.replace('id = "ugv1"', 'id = "observer"', 1))
    with pytest.raises(ConfigError, match="'observer' is reserved"):
        roster(load_scenario(str(path)))
    assert FixSource.parse("cam1:camera") == FixSource("cam1", "camera")


def test_every_shipped_zenoh_config_loads_with_multicast_off_and_clients_in_client_mode():
    for f in sorted(CONFIGS.glob("*.json5")):
        conf = zenoh_config(config_file=f)
        assert json.loads(conf.get_json("scouting/multicast/enabled")) is False, f.name
        if f.name.startswith("client"):
            assert json.loads(conf.get_json("mode")) == "client", f.name
