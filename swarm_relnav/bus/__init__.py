"""Zenoh transport of the swarm: key space, session config, typed bus, liveliness.

``wire`` defines what travels; this package defines where (keys, DESIGN 5.3)
and how (QoS, queues, sequence tracking). See docs/transport.md.
"""

from .config import MODES, check_endpoint, zenoh_config
from .keys import (
    ROOT,
    SWARM,
    UNKNOWN_TARGET,
    KeySpaceError,
    ParsedKey,
    alive_key,
    alive_subscription_key,
    fix_key,
    fix_subscription_keys,
    health_key,
    parse_key,
    root_keyexpr,
    scan_key,
    source_fixes_keyexpr,
    state_key,
    swarm_keyexpr,
    topic_keyexpr,
)
from .liveliness import AliveEvent, LivelinessWatcher
from .queue import DropOldestQueue
from .session import ENCODING, QOS, BusCounters, BusError, Qos, RelnavBus, key_of
from .subscription import KeyMismatchError, Received, SeqTracker, Subscription, check_key

__all__ = [
    "MODES", "check_endpoint", "zenoh_config",
    "ROOT", "SWARM", "UNKNOWN_TARGET", "KeySpaceError", "ParsedKey", "alive_key",
    "alive_subscription_key", "fix_key", "fix_subscription_keys", "health_key", "parse_key",
    "root_keyexpr", "scan_key", "source_fixes_keyexpr", "state_key", "swarm_keyexpr",
    "topic_keyexpr",
    "AliveEvent", "LivelinessWatcher", "DropOldestQueue",
    "ENCODING", "QOS", "BusCounters", "BusError", "Qos", "RelnavBus", "key_of",
    "KeyMismatchError", "Received", "SeqTracker", "Subscription", "check_key",
]
