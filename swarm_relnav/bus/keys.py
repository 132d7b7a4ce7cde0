"""The Zenoh key space of the swarm (DESIGN.md section 5.3).

::

    relnav/SWARM/fix/KIND/SOURCE/TARGET   RelativeFix  (KIND laser: SOURCE = UGV id;
                                                        KIND radio: SOURCE = anchor set id)
    relnav/SWARM/state/AGENT_ID           NavState
    relnav/SWARM/scan/UGV_ID              Scan
    relnav/SWARM/health/AGENT_ID          Health
    relnav/SWARM/alive/ROLE/AGENT_ID      liveliness token
    relnav/SWARM/epoch                    queryable: the swarm epoch wall-clock agents agree on
    relnav/SWARM/probe/NAME               link probes (the simulator's start-up handshake)

SWARM, SOURCE, TARGET and AGENT_ID are ids (``[A-Za-z0-9_-]{1,32}``; TARGET may be
``unknown``), KIND and ROLE are kinds (``[a-z0-9_]{1,16}``), so no key part can
contain a Zenoh wildcard or separator.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

from swarm_relnav.errors import InputError
from swarm_relnav.wire import (
    ID_PATTERN,
    KIND_PATTERN,
    Health,
    Message,
    NavState,
    RelativeFix,
    Scan,
    valid_id,
    valid_kind,
)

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
    "epoch_key",
    "probe_key",
    "key_of",
    "topic_of",
    "fix_subscription_keys",
    "state_subscription_key",
    "health_subscription_key",
    "probe_subscription_key",
    "alive_subscription_key",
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


@lru_cache(maxsize=64)
def _prefix(swarm: str) -> str:
    """``relnav/SWARM/``, SWARM checked once per swarm name."""
    return f"{ROOT}/{_id('swarm', swarm)}/"


def fix_key(kind: str, source: str, target: str, swarm: str = SWARM) -> str:
    """``relnav/SWARM/fix/KIND/SOURCE/TARGET``."""
    return (f"{_prefix(swarm)}fix/{_kind('kind', kind)}/{_id('source', source)}/"
            f"{_id('target', target)}")


def state_key(agent_id: str, swarm: str = SWARM) -> str:
    """``relnav/SWARM/state/AGENT_ID``."""
    return f"{_prefix(swarm)}state/{_id('agent_id', agent_id)}"


def scan_key(ugv_id: str, swarm: str = SWARM) -> str:
    """``relnav/SWARM/scan/UGV_ID``."""
    return f"{_prefix(swarm)}scan/{_id('ugv_id', ugv_id)}"


def health_key(agent_id: str, swarm: str = SWARM) -> str:
    """``relnav/SWARM/health/AGENT_ID``."""
    return f"{_prefix(swarm)}health/{_id('agent_id', agent_id)}"


def alive_key(role: str, agent_id: str, swarm: str = SWARM) -> str:
    """``relnav/SWARM/alive/ROLE/AGENT_ID`` (a liveliness token)."""
    return f"{_prefix(swarm)}alive/{_kind('role', role)}/{_id('agent_id', agent_id)}"


def epoch_key(swarm: str = SWARM) -> str:
    """``relnav/SWARM/epoch``: where the swarm epoch is asked for and answered."""
    return f"{_prefix(swarm)}epoch"


def probe_key(name: str, swarm: str = SWARM) -> str:
    """``relnav/SWARM/probe/NAME``: a link probe sent by the session called ``name``."""
    return f"{_prefix(swarm)}probe/{_id('name', name)}"


def probe_subscription_key(swarm: str = SWARM) -> str:
    """Key expression of every link probe of one swarm."""
    return f"{_prefix(swarm)}probe/*"


def topic_of(msg: Message) -> str:
    """``msg``'s key after ``relnav/SWARM/``: ``fix/KIND/SOURCE/TARGET``, ``state/ID``, ...

    The parts come from the message's own fields, which its constructor (or the
    decoder) validated as ids and kinds, so they are not checked again here.
    """
    if type(msg) is RelativeFix:
        return f"fix/{msg.kind}/{msg.src}/{msg.target}"
    if type(msg) is NavState:
        return f"state/{msg.src}"
    if type(msg) is Scan:
        return f"scan/{msg.src}"
    if type(msg) is Health:
        return f"health/{msg.src}"
    raise TypeError(f"msg: not a wire message: {type(msg).__name__}")


def key_of(msg: Message, swarm: str = SWARM) -> str:
    """The key ``msg`` is published on (DESIGN 5.3); a fix's SOURCE is its ``src``."""
    return _prefix(swarm) + topic_of(msg)


def fix_subscription_keys(target: str, swarm: str = SWARM) -> tuple[str, str]:
    """The two key expressions a UAV subscribes to: fixes of ``target`` and of ``unknown``."""
    base = f"{_prefix(swarm)}fix/*/*"
    return f"{base}/{_id('target', target)}", f"{base}/{UNKNOWN_TARGET}"


def state_subscription_key(swarm: str = SWARM) -> str:
    """Key expression of every agent's NavState."""
    return f"{_prefix(swarm)}state/*"


def health_subscription_key(swarm: str = SWARM) -> str:
    """Key expression of every agent's Health."""
    return f"{_prefix(swarm)}health/*"


def alive_subscription_key(role: str | None = None, swarm: str = SWARM) -> str:
    """Liveliness key expression of every agent, or of one role."""
    role_part = "*" if role is None else _kind("role", role)
    return f"{_prefix(swarm)}alive/{role_part}/*"


def source_fixes_keyexpr(kind: str, source: str, swarm: str = SWARM) -> str:
    """``relnav/SWARM/fix/KIND/SOURCE/*``: every fix one source sends, whatever its target."""
    return f"{_prefix(swarm)}fix/{_kind('kind', kind)}/{_id('source', source)}/*"


def swarm_keyexpr(swarm: str = SWARM) -> str:
    """``relnav/SWARM/**``: everything of one swarm."""
    return f"{_prefix(swarm)}**"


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
