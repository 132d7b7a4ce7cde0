"""The router's access control, generated from a scenario's roster (Zenoh 1.x ``access_control``).

Every identity is one ACL subject, matched by its user name (user/password
authentication) or by the common name of its TLS client certificate (mutual
TLS). Permission is ``deny`` unless a rule allows it, and a rule allows a
message only on key expressions that *include* the message's key (Zenoh's
``nodes_including``): a put on ``relnav/S/fix/laser/ugv2/uav1`` is not allowed
by a rule on ``relnav/S/fix/laser/ugv1/*``. Ingress rules judge the session a
message comes from, egress rules the session it goes to.

==============  =================================================================
identity        may put (ingress) and declare tokens; receives (egress)
==============  =================================================================
UGV ``ID``      ``fix/laser/ID/*``, ``scan/ID``; receives every ``state/*``
UAV ``ID``      receives ``fix/*/*/ID``, ``fix/*/*/unknown``, every ``health/*``;
                watches the liveliness tokens ``alive/*/*``
beacon ``ID``   nothing more; the radio host also ``fix/radio/SET/*`` and the
                token ``alive/radio/SET`` for each anchor set, and receives ``state/*``
source ``ID``   (a third-party fix source of KIND) ``fix/KIND/ID/*``; receives ``state/*``
``observer``    puts nothing; receives everything of the swarm, watches the tokens
``router``      the other routers of a mesh: everything of the swarm, both ways
==============  =================================================================

Every agent and source also puts its own ``state/ID`` and ``health/ID`` and
holds its token ``alive/ROLE/ID`` (a source's ROLE is its KIND). Everyone may
declare subscribers anywhere under ``relnav/**`` (a declaration carries no
data; the egress rules decide what is delivered; a publishing client needs
its subscribers' declarations, or it sends nothing), and the agents may serve
and query the swarm epoch (`agents.realtime`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass

from agents.scenario import Scenario
from swarm_relnav.bus import (
    alive_key,
    alive_subscription_key,
    epoch_key,
    fix_subscription_keys,
    health_key,
    health_subscription_key,
    root_keyexpr,
    scan_key,
    source_fixes_keyexpr,
    state_key,
    state_subscription_key,
    swarm_keyexpr,
)
from swarm_relnav.errors import ConfigError
from swarm_relnav.radio import RADIO_KIND, anchor_set_id
from swarm_relnav.wire import ID_PATTERN, KIND_PATTERN, valid_id, valid_kind

__all__ = ["OBSERVER", "ROUTER", "PLACEHOLDER", "FixSource", "Identity", "roster",
           "access_control", "router_config", "client_config", "render", "users_text"]

OBSERVER = "observer"
ROUTER = "router"
PLACEHOLDER = "CHANGE_ME"
LASER_KIND = "laser"
LISTEN_PORT = 7447
# A vanished agent's liveliness token goes within 3 s (the lease of configs/zenoh/router.json5).
LINK_TX = {"lease": 3000, "keep_alive": 4}
BOTH_FLOWS = ("ingress", "egress")
ALL_MESSAGES = ("put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                "liveliness_token", "liveliness_query", "declare_liveliness_subscriber")


@dataclass(frozen=True)
class FixSource:
    """A third-party positioning subsystem: fixes of ``kind`` sent under its ``id``."""

    id: str
    kind: str

    @classmethod
    def parse(cls, text: str, option: str = "--source") -> FixSource:
        """``ID:KIND``, e.g. ``cam1:camera``; raises `ConfigError` naming ``option``."""
        sid, sep, kind = text.partition(":")
        if not sep or not valid_id(sid) or not valid_kind(kind):
            raise ConfigError(f"{option}: {text!r} is not ID:KIND (ID {ID_PATTERN}, "
                              f"KIND {KIND_PATTERN})")
        return cls(sid, kind)


@dataclass(frozen=True)
class Identity:
    """What one ACL subject may do; every entry is a Zenoh key expression.

    Attributes
    ----------
    id : user name or certificate common name.
    role : ``ugv``, ``uav``, ``beacon``, a source's KIND, ``observer`` or ``router``.
    puts : keys it may put (ingress).
    tokens : liveliness tokens it may declare (ingress).
    receives : puts delivered to it (egress).
    watches_alive : it may subscribe to and query the swarm's liveliness tokens and gets them.
    epoch : it may serve and query the swarm epoch.
    """

    id: str
    role: str
    puts: tuple[str, ...] = ()
    tokens: tuple[str, ...] = ()
    receives: tuple[str, ...] = ()
    watches_alive: bool = False
    epoch: bool = False


def _member(aid: str, role: str, swarm: str, puts=(), tokens=(), receives=(), **kw) -> Identity:
    return Identity(aid, role, (*puts, state_key(aid, swarm), health_key(aid, swarm)),
                    (alive_key(role, aid, swarm), *tokens), tuple(receives), **kw)


def _anchor_sets(sc: Scenario) -> tuple[str, ...]:
    schedule = sc.radio.schedule.build()
    return tuple(dict.fromkeys(anchor_set_id(a) for a in schedule.anchor_sets() if a))


def roster(sc: Scenario, sources: Sequence[FixSource] = ()) -> tuple[Identity, ...]:
    """Every identity of the scenario's swarm, in roster order, then the sources, observer, router.

    Raises
    ------
    ConfigError
        An agent named ``observer`` or ``router``, a source whose id is already taken, or
        a radio source named like one of the radio host's anchor sets.
    """
    reserved = {OBSERVER, ROUTER}
    for aid in sc.agent_ids:
        if aid in reserved:
            raise ConfigError(f"{sc.name}: agent id {aid!r} is reserved for the ACL's "
                              f"{aid} identity")
    s = sc.swarm
    states = (state_subscription_key(s),)
    out = [_member(u.id, "ugv", s, (source_fixes_keyexpr(LASER_KIND, u.id, s), scan_key(u.id, s)),
                   receives=states, epoch=True) for u in sc.ugvs]
    out += [_member(u.id, "uav", s, receives=(*fix_subscription_keys(u.id, s),
                                              health_subscription_key(s)),
                    watches_alive=True, epoch=True) for u in sc.uavs]
    for b in sc.beacons:
        if sc.radio.enabled and b.id == sc.radio.host:
            sets = _anchor_sets(sc)
            out.append(_member(b.id, "beacon", s,
                               tuple(source_fixes_keyexpr(RADIO_KIND, a, s) for a in sets),
                               tuple(alive_key(RADIO_KIND, a, s) for a in sets), states,
                               epoch=True))
        else:
            out.append(_member(b.id, "beacon", s, epoch=True))
    taken = {i.id for i in out} | reserved
    anchor_sets = set(_anchor_sets(sc)) if sc.radio.enabled else set()
    for src in sources:
        if src.id in taken:
            raise ConfigError(f"--source: id {src.id!r} is already an identity of {sc.name}")
        if src.kind == RADIO_KIND and src.id in anchor_sets:
            raise ConfigError(f"--source: {src.id}:{src.kind} would publish as the radio "
                              f"host's anchor set {src.id!r} of {sc.name}")
        taken.add(src.id)
        out.append(_member(src.id, src.kind, s, (source_fixes_keyexpr(src.kind, src.id, s),),
                           receives=states))
    out.append(Identity(OBSERVER, OBSERVER, receives=(swarm_keyexpr(s),), watches_alive=True))
    out.append(Identity(ROUTER, ROUTER))
    return tuple(out)


def _rule(rule_id: str, messages: Sequence[str], flows: Sequence[str],
          key_exprs: Sequence[str]) -> dict:
    return {"id": rule_id, "messages": list(messages), "flows": list(flows),
            "permission": "allow", "key_exprs": list(key_exprs)}


def access_control(identities: Sequence[Identity], swarm: str, *, mtls: bool) -> dict:
    """The ``access_control`` section: default deny, one subject and one policy per identity.

    ``mtls`` matches subjects by ``cert_common_names``, else by ``usernames``. Rules
    shared by several identities come once; each identity's own rules are named
    ``ID/put``, ``ID/tokens`` and ``ID/receive``.
    """
    alive = alive_subscription_key(None, swarm)
    shared = {r["id"]: r for r in (
        _rule("subscribe", ["declare_subscriber"], BOTH_FLOWS, [root_keyexpr()]),
        _rule("watch_alive", ["declare_liveliness_subscriber", "liveliness_query"],
              ["ingress"], [alive]),
        _rule("alive_tokens", ["liveliness_token"], ["egress"], [alive]),
        _rule("epoch", ["declare_queryable", "query", "reply"], BOTH_FLOWS, [epoch_key(swarm)]),
        _rule("mesh", ALL_MESSAGES, BOTH_FLOWS, [swarm_keyexpr(swarm)]),
    )}
    used: set[str] = set()
    own_rules: list[dict] = []
    policies = []
    for ident in identities:
        own = [_rule(f"{ident.id}/{name}", messages, [flow], keys)
               for name, messages, flow, keys in (
                   ("put", ["put"], "ingress", ident.puts),
                   ("tokens", ["liveliness_token"], "ingress", ident.tokens),
                   ("receive", ["put"], "egress", ident.receives)) if keys]
        names = ["subscribe", *(["mesh"] if ident.role == ROUTER else []),
                 *(r["id"] for r in own),
                 *(["watch_alive", "alive_tokens"] if ident.watches_alive else []),
                 *(["epoch"] if ident.epoch else [])]
        own_rules += own
        used.update(names)
        policies.append({"id": ident.id, "rules": names, "subjects": [ident.id]})
    field = "cert_common_names" if mtls else "usernames"
    rules = [r for name, r in shared.items() if name in used] + own_rules
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": [{"id": i.id, field: [i.id]} for i in identities],
            "policies": policies}


def router_config(identities: Sequence[Identity], swarm: str, *, mtls: bool,
                  users_file: str = "zenoh-users.txt", password: str = PLACEHOLDER) -> dict:
    """A router's Zenoh configuration with the access control of ``identities``.

    With ``mtls`` every session presents a client certificate signed by ``tls/ca.pem``;
    otherwise every session authenticates with a user name and password from
    ``users_file`` (one ``user:password`` a line), and ``password`` is what this router
    presents as user ``router`` to the routers it connects to.
    """
    proto = "tls" if mtls else "tcp"
    transport: dict = {"link": {"tx": dict(LINK_TX)}}
    if mtls:
        transport["link"]["tls"] = {
            "root_ca_certificate": "tls/ca.pem",
            "listen_certificate": "tls/router.pem", "listen_private_key": "tls/router.key",
            "enable_mtls": True,
            "connect_certificate": "tls/router.pem", "connect_private_key": "tls/router.key"}
    else:
        transport["auth"] = {"usrpwd": {"user": ROUTER, "password": password,
                                        "dictionary_file": users_file}}
    return {"mode": "router",
            "listen": {"endpoints": [f"{proto}/0.0.0.0:{LISTEN_PORT}"]},
            "connect": {"endpoints": []},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": True}},
            "transport": transport,
            "access_control": access_control(identities, swarm, mtls=mtls)}


def client_config(*, mtls: bool, user: str = PLACEHOLDER, password: str = PLACEHOLDER,
                  cert: str = "client") -> dict:
    """A client of `router_config`: as ``user`` with ``password``, or (``mtls``) presenting
    ``tls/CERT.pem`` and ``tls/CERT.key``, whose common name is the identity."""
    link: dict = {"tx": dict(LINK_TX)}
    conf: dict = {"mode": "client",
                  "connect": {"endpoints": [f"tls/localhost:{LISTEN_PORT}" if mtls else
                                            f"tcp/127.0.0.1:{LISTEN_PORT}"]},
                  "scouting": {"multicast": {"enabled": False}},
                  "transport": {"link": link}}
    if mtls:
        link["tls"] = {"root_ca_certificate": "tls/ca.pem", "enable_mtls": True,
                       "connect_certificate": f"tls/{cert}.pem",
                       "connect_private_key": f"tls/{cert}.key"}
    else:
        conf["transport"]["auth"] = {"usrpwd": {"user": user, "password": password}}
    return conf


def render(conf: dict, comment: str) -> str:
    """JSON5 text of ``conf`` (JSON, lists of plain values on one line) after ``//`` comment
    lines."""
    head = "".join(f"// {line}".rstrip() + "\n" for line in comment.splitlines())
    return head + _json(conf, 0) + "\n"


def _json(value, depth: int) -> str:
    pad, inner = "  " * depth, "  " * (depth + 1)
    if isinstance(value, dict) and value:
        items = (f"{inner}{json.dumps(k)}: {_json(v, depth + 1)}" for k, v in value.items())
        return "{\n" + ",\n".join(items) + f"\n{pad}}}"
    if isinstance(value, list) and any(isinstance(v, (dict, list)) for v in value):
        return "[\n" + ",\n".join(inner + _json(v, depth + 1) for v in value) + f"\n{pad}]"
    return json.dumps(value)


def users_text(passwords: dict[str, str]) -> str:
    """The router's ``dictionary_file``: one ``user:password`` a line."""
    return "".join(f"{user}:{pw}\n" for user, pw in passwords.items())
