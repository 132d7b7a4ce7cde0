"""AidingConfig loading and the pure decision functions of swarm_relnav.aiding.policy."""

import dataclasses
import math

import pytest

from swarm_relnav.aiding import (
    DEFAULT_SOURCES,
    GENERIC_SOURCE,
    AidingConfig,
    SenderStatus,
    SourceConfig,
    may_reset,
    select_mode,
    sender_fault,
)
from swarm_relnav.config import Where
from swarm_relnav.errors import ConfigError

WHERE = Where("uav.toml", "uav[0].aiding")


def test_from_mapping_overrides_key_by_key_and_fills_defaults():
    cfg = AidingConfig.from_mapping({"kinds": ["radio", "laser", "camera"], "max_seq_gap": 5,
                                     "laser": {"stale_after_s": 6.0}}, WHERE)
    assert cfg.kinds == ("radio", "laser", "camera") and cfg.max_seq_gap == 5
    assert cfg.source("laser").stale_after_s == 6.0
    assert cfg.source("laser").max_rate_hz == DEFAULT_SOURCES["laser"].max_rate_hz
    assert cfg.source("radio") == DEFAULT_SOURCES["radio"]
    assert cfg.source("camera") == GENERIC_SOURCE and not GENERIC_SOURCE.trusted


def test_to_mapping_reads_back_to_the_same_config():
    cfg = AidingConfig.from_mapping({"kinds": ["laser", "camera"], "max_senders": 4,
                                     "camera": {"trusted": True, "stale_after_s": 0.2}}, WHERE)
    table = cfg.to_mapping()
    assert set(table["laser"]) == set(table["camera"]) == {
        f.name for f in dataclasses.fields(SourceConfig)}
    assert AidingConfig.from_mapping(table, WHERE) == cfg


@pytest.mark.parametrize("table, message", [
    ({"kind": ["radio"]}, "uav[0].aiding.kind: unknown key"),
    ({"sources": {}}, "uav[0].aiding.sources: unknown key"),
    ({"camera": {}}, "uav[0].aiding.camera: unknown key"),  # a table for an unlisted kind
    ({"laser": {"stale_s": 1.0}}, "uav[0].aiding.laser.stale_s: unknown key"),
    ({"laser": {"max_rate_hz": -1.0}}, "uav[0].aiding.laser.max_rate_hz: must be"),
    ({"laser": {"trusted": "yes"}}, "uav[0].aiding.laser.trusted: expected true or false"),
    ({"laser": {"max_rejects": 2.5}}, "uav[0].aiding.laser.max_rejects: expected an integer"),
    ({"laser": 3}, "uav[0].aiding.laser: expected a table"),
    ({"kinds": "radio"}, "uav[0].aiding.kinds: expected a list"),
    ({"kinds": ["radio", "Laser"]}, "uav[0].aiding.kinds: 'Laser' does not match"),
    ({"kinds": ["radio", "radio"]}, "uav[0].aiding.kinds: a kind is listed twice"),
    ({"kinds": []}, "uav[0].aiding.kinds: expected a non-empty list"),
    ({"kinds": ["none"]}, "uav[0].aiding.kinds: 'none' is the coasting mode"),
    ({"suspect_hold_s": math.nan}, "uav[0].aiding.suspect_hold_s: expected a number"),
    ({"max_senders": 0}, "uav[0].aiding.max_senders: must be >= 1"),
])
def test_from_mapping_rejects_bad_tables_naming_file_and_key(table, message):
    with pytest.raises(ConfigError) as exc:
        AidingConfig.from_mapping(table, WHERE)
    assert str(exc.value).startswith(f"uav.toml: {message}"), str(exc.value)


def _sender(rx, rejects=(), passes=0, health="ok", max_rejects=3):
    s = SenderStatus("ugv1", max_rejects, last_rx_s=rx, passes=passes, health=health)
    s.reject_t_s.extend(rejects)
    return s


def test_sender_fault_order_and_reject_window():
    cfg = SourceConfig(stale_after_s=1.0, max_rejects=3, reject_window_s=2.0,
                       recover_accepts=2, require_alive=True)
    assert sender_fault(_sender(9.5), cfg, True, 10.0) == ""
    assert sender_fault(_sender(9.5), cfg, False, 10.0) == "not_alive"
    assert sender_fault(_sender(9.5), cfg, None, 10.0) == "not_announced"
    assert sender_fault(_sender(-math.inf), cfg, True, 10.0) == "no_fix"
    assert sender_fault(_sender(8.9), cfg, True, 10.0) == "stale"
    assert sender_fault(_sender(9.5, health="failed"), cfg, True, 10.0) == "health_failed"
    assert sender_fault(_sender(9.5, (8.5, 9.0, 9.5)), cfg, True, 10.0) == "rejects"
    assert sender_fault(_sender(9.5, (7.5, 9.0, 9.5)), cfg, True, 10.0) == ""  # outside window
    assert sender_fault(_sender(9.5, (8.5, 9.0, 9.5), passes=2), cfg, True, 10.0) == ""


def test_select_mode_priority_hysteresis_reacquire_and_none():
    kinds = ("radio", "laser", "camera")
    no = dict.fromkeys(kinds, False)
    ok = {"radio": "", "laser": "", "camera": ""}
    # from none: the best healthy kind at once
    assert select_mode(kinds, ok, "none", no, no)[0] == "radio"
    # a healthy lower kind is pre-empted only when the higher one is ready
    assert select_mode(kinds, ok, "laser", no, no) == ("laser", "")
    mode, why = select_mode(kinds, ok, "laser", {**no, "radio": True}, no)
    assert mode == "radio" and "recovered" in why
    # an unhealthy active kind is left at once, without hysteresis
    mode, why = select_mode(kinds, {**ok, "radio": "stale"}, "radio", no, no)
    assert mode == "laser" and "radio stale" in why
    bad = {"radio": "stale", "laser": "rejects", "camera": "no_fix"}
    assert select_mode(kinds, bad, "laser", no, {**no, "laser": True}) == ("laser", "")
    mode, why = select_mode(kinds, bad, "laser", no, no)
    assert mode == "none" and "laser rejects" in why
    assert select_mode(kinds, bad, "none", no, no) == ("none", "")


@pytest.mark.parametrize("trusted, active, alive, suspect, other, expect", [
    (True, True, True, False, False, True),
    (False, True, True, False, False, False),   # untrusted kind
    (True, False, True, False, False, False),   # standby kind
    (True, True, None, False, False, False),    # unknown sender: no token
    (True, True, False, False, False, False),   # token gone
    (True, True, True, True, False, False),     # rate violation or sequence anomaly
    (True, True, True, False, True, False),     # another kind is healthy: drop, don't reset
])
def test_may_reset_needs_every_condition(trusted, active, alive, suspect, other, expect):
    assert may_reset(SourceConfig(trusted=trusted), active, alive, suspect, other) is expect
