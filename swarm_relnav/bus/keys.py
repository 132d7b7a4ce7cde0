"""The Zenoh key space of the swarm (DESIGN.md section 5.3).

::

    relnav/SWARM/fix/KIND/SOURCE/TARGET   RelativeFix  (KIND laser: SOURCE = UGV id;
                                                        KIND radio: SOURCE = anchor set id)
    relnav/SWARM/state/AGENT_ID           NavState
    relnav/SWARM/scan/UGV_ID              Scan
    relnav/SWARM/health/AGENT_ID          Health
    relnav/SWARM/alive/ROLE/AGENT_ID      liveliness token

SWARM, SOURCE, TARGET and AGENT_ID are ids (``[A-Za-z0-9_-]{1,32}``; TARGET may be
``unknown``), KIND and ROLE are kinds (``[a-z0-9_]{1,16}``), so no key part can
contain a Zenoh wildcard or separator.
"""

from __future__ import annotations

from dataclasses import dataclass

from swarm_relnav.errors import InputError
from swarm_relnav.wire import ID_PATTERN, KIND_PATTERN, valid_id, valid_kind

__all__ = [
    "ROOT",
    "SWARM",
    "UNKNOWN_TARGET",
    "ParsedKey",
    "KeySpaceError",
    "fix_key",
    "state_key",
    "scan_key",
    "health_key",
    "alive_key",
    "fix_subscription_keys",
    "alive_subscription_key",
    "topic_keyexpr",
    "source_fixes_keyexpr",
    "swarm_keyexpr",
    "root_keyexpr",
    "parse_key",
]

ROOT = "relnav"
SWARM = "default"
UNKNOWN_TARGET = "unknown"


class KeySpaceError(InputError):
    """A key, or a part given to build one, is not in the relnav key space."""


def _id(name: str, value: str) -> str:
    if not valid_id(value):
        raise KeySpaceError(f"{name}: {value!r} does not match {ID_PATTERN}")
    return value


def _kind(name: str, value: str) -> str:
    if not valid_kind(value):
        raise KeySpaceError(f"{name}: {value!r} does not match {KIND_PATTERN}")
    return value


def fix_key(kind: str, source: str, target: str, swarm: str = SWARM) -> str:
    """``relnav/SWARM/fix/KIND/SOURCE/TARGET``."""
    return (f"{ROOT}/{_id('swarm', swarm)}/fix/{_kind('kind', kind)}/{_id('source', source)}/"
            f"{_id('target', target)}")


def state_key(agent_id: str, swarm: str = SWARM) -> str:
    """``relnav/SWARM/state/AGENT_ID``."""
    return f"{ROOT}/{_id('swarm', swarm)}/state/{_id('agent_id', agent_id)}"


def scan_key(ugv_id: str, swarm: str = SWARM) -> str:
    """``relnav/SWARM/scan/UGV_ID``."""
    return f"{ROOT}/{_id('swarm', swarm)}/scan/{_id('ugv_id', ugv_id)}"


def health_key(agent_id: str, swarm: str = SWARM) -> str:
    """``relnav/SWARM/health/AGENT_ID``."""
    return f"{ROOT}/{_id('swarm', swarm)}/health/{_id('agent_id', agent_id)}"


def alive_key(role: str, agent_id: str, swarm: str = SWARM) -> str:
    """``relnav/SWARM/alive/ROLE/AGENT_ID`` (a liveliness token)."""
    return f"{ROOT}/{_id('swarm', swarm)}/alive/{_kind('role', role)}/{_id('agent_id', agent_id)}"


def fix_subscription_keys(target: str, swarm: str = SWARM) -> tuple[str, str]:
    """The two key expressions a UAV subscribes to: fixes of ``target`` and of ``unknown``."""
    base = f"{ROOT}/{_id('swarm', swarm)}/fix/*/*"
    return f"{base}/{_id('target', target)}", f"{base}/{UNKNOWN_TARGET}"


def alive_subscription_key(role: str | None = None, swarm: str = SWARM) -> str:
    """Liveliness key expression of every agent, or of one role."""
    role_part = "*" if role is None else _kind("role", role)
    return f"{ROOT}/{_id('swarm', swarm)}/alive/{role_part}/*"


def topic_keyexpr(topic: str, swarm: str = SWARM) -> str:
    """``relnav/SWARM/TOPIC/*`` for ``state``, ``scan`` or ``health``: that topic of every agent."""
    if topic not in ("state", "scan", "health"):
        raise KeySpaceError(f"topic: {topic!r} is not one of state, scan, health")
    return f"{ROOT}/{_id('swarm', swarm)}/{topic}/*"


def source_fixes_keyexpr(kind: str, source: str, swarm: str = SWARM) -> str:
    """``relnav/SWARM/fix/KIND/SOURCE/*``: every fix one source sends, whatever its target."""
    return f"{ROOT}/{_id('swarm', swarm)}/fix/{_kind('kind', kind)}/{_id('source', source)}/*"


def swarm_keyexpr(swarm: str = SWARM) -> str:
    """``relnav/SWARM/**``: everything of one swarm."""
    return f"{ROOT}/{_id('swarm', swarm)}/**"


def root_keyexpr() -> str:
    """``relnav/**``: everything of every swarm."""
    return f"{ROOT}/**"


@dataclass(frozen=True)
class ParsedKey:
    """A concrete key split into its parts; parts a topic does not have are None.

    ``topic`` is ``"fix"``, ``"state"``, ``"scan"``, ``"health"`` or ``"alive"``.
    ``agent_id`` is the publishing agent for state/scan/health/alive and the
    SOURCE for fix; ``kind`` is a fix's KIND, ``role`` an alive token's ROLE.
    """

    swarm: str
    topic: str
    agent_id: str
    kind: str | None = None
    target: str | None = None
    role: str | None = None


_TOPIC_LEN = {"fix": 6, "state": 4, "scan": 4, "health": 4, "alive": 5}


def parse_key(key: str) -> ParsedKey:
    """Split a concrete relnav key; raises `KeySpaceError` naming the key if it is not one."""
    parts = str(key).split("/")
    if len(parts) < 4 or parts[0] != ROOT or _TOPIC_LEN.get(parts[2]) != len(parts):
        raise KeySpaceError(f"key: {key!r} is not a relnav/SWARM/... key")
    try:
        swarm, topic = _id("swarm", parts[1]), parts[2]
        if topic == "fix":
            return ParsedKey(swarm, topic, _id("source", parts[4]), kind=_kind("kind", parts[3]),
                             target=_id("target", parts[5]))
        if topic == "alive":
            return ParsedKey(swarm, topic, _id("agent_id", parts[4]), role=_kind("role", parts[3]))
        return ParsedKey(swarm, topic, _id("agent_id", parts[3]))
    except KeySpaceError as exc:
        raise KeySpaceError(f"key {key!r}: {exc}") from None
