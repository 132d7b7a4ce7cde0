"""Zenoh transport of the swarm: key space, session config, typed bus, liveliness.

``wire`` defines what travels; this package defines where (keys, DESIGN 5.3)
and how (QoS, queues, sequence tracking). See docs/transport.md.
"""

from .config import CONNECT_RETRY, MODES, check_endpoint, zenoh_config
from .keys import (
    ROOT,
    SWARM,
    UNKNOWN_TARGET,
    KeySpaceError,
    ParsedKey,
    alive_key,
    alive_subscription_key,
    epoch_key,
    fix_key,
    fix_subscription_keys,
    health_key,
    health_subscription_key,
    key_of,
    parse_key,
    probe_key,
    probe_subscription_key,
    root_keyexpr,
    scan_key,
    source_fixes_keyexpr,
    state_key,
    state_subscription_key,
    swarm_keyexpr,
    topic_of,
)
from .liveliness import AliveEvent, LivelinessWatcher
from .probe import LinkProbe
from .queue import DropOldestQueue
from .session import ENCODING, QOS, UNNUMBERED, BusCounters, BusError, Qos, RelnavBus
from .subscription import KeyMismatchError, Received, SeqTracker, Subscription, check_key

__all__ = [
    "CONNECT_RETRY", "MODES", "check_endpoint", "zenoh_config",
    "ROOT", "SWARM", "UNKNOWN_TARGET", "KeySpaceError", "ParsedKey", "alive_key",
    "alive_subscription_key", "epoch_key", "fix_key", "fix_subscription_keys", "health_key",
    "health_subscription_key", "key_of", "parse_key", "probe_key", "probe_subscription_key",
    "root_keyexpr", "scan_key", "source_fixes_keyexpr", "state_key", "state_subscription_key",
    "swarm_keyexpr", "topic_of",
    "AliveEvent", "LivelinessWatcher", "LinkProbe", "DropOldestQueue",
    "ENCODING", "QOS", "UNNUMBERED", "BusCounters", "BusError", "Qos", "RelnavBus",
    "KeyMismatchError", "Received", "SeqTracker", "Subscription", "check_key",
]
