"""``--set KEY=VALUE`` / ``--sweep``: parsing, applying to the scenario mapping, validation."""

from __future__ import annotations

import pytest

from agents.cli import main
from agents.overrides import (
    Override,
    apply_overrides,
    parse_set,
    parse_sweep,
)
from agents.scenario import load_scenario, scenario_digest
from swarm_relnav.errors import ConfigError


def test_values_are_toml_literals_and_bare_words_strings():
    assert parse_set("uav.uav1.aiding.laser.stale_after_s=8.0") == Override(
        "uav.uav1.aiding.laser.stale_after_s", 8.0)
    assert parse_set("world.clutter=[]").value == []
    assert parse_set("seed=7").value == 7 and isinstance(parse_set("seed=7").value, int)
    assert parse_set("ugv.ugv1.scanner.turret=track").value == "track"
    assert parse_set('ugv.ugv1.scanner.turret="track"').value == "track"
    assert parse_set("radio.ranging={ sigma_m = 0.1 }").value == {"sigma_m": 0.1}
    assert parse_set("paper_comparison=false").value is False
    for bad in ("seed", "seed=", "a..b=1", "=3", "x=[1,"):
        with pytest.raises(ConfigError):
            parse_set(bad)


def test_sweep_forms():
    assert parse_sweep("radio.ranging.sigma_m=0.02,0.05,0.1") == (
        "radio.ranging.sigma_m", [0.02, 0.05, 0.1])
    assert parse_sweep("radio.ranging.sigma_m=[0.02, 0.05]") == (
        "radio.ranging.sigma_m", [0.02, 0.05])
    box = "{ centre_n_m = [1, 2, 3], size_m = [1, 1, 1] }"
    assert parse_sweep(f"world.clutter=[[], [{box}]]")[1] == [
        [], [{"centre_n_m": [1, 2, 3], "size_m": [1, 1, 1]}]]
    with pytest.raises(ConfigError, match="twice"):
        parse_sweep("seed=1,1")


def test_array_entries_by_id_or_index_and_missing_tables_created():
    raw = {"uav": [{"id": "uav1", "aiding": {}}, {"id": "uav2"}],
           "radio": {"faults": [{"start_s": 1.0}]}}
    out = apply_overrides(raw, [Override("uav.uav2.aiding.laser.stale_after_s", 8.0),
                                Override("radio.faults.0.start_s", 5.0),
                                Override("uav.uav1", {"id": "uav1", "takeoff_s": 3.0})])
    assert out["uav"][1]["aiding"] == {"laser": {"stale_after_s": 8.0}}
    assert out["radio"]["faults"][0]["start_s"] == 5.0
    assert out["uav"][0] == {"id": "uav1", "takeoff_s": 3.0}
    assert raw["uav"][1] == {"id": "uav2"} and raw["radio"]["faults"][0]["start_s"] == 1.0
    with pytest.raises(ConfigError, match="no entry 'uav9' .ids: uav1, uav2"):
        apply_overrides(raw, [Override("uav.uav9.takeoff_s", 1.0)])
    with pytest.raises(ConfigError, match="uav.uav1.id is a value"):
        apply_overrides(raw, [Override("uav.uav1.id.x", 1.0)])


def test_overrides_reach_the_validated_scenario_and_its_digest():
    base = load_scenario("paper_circle")
    sc = load_scenario("paper_circle", [parse_set("uav.uav1.takeoff_s=8.0"),
                                        parse_set("world.clutter=[]"),
                                        parse_set("ugv.ugv1.scanner.turret=rotate")])
    assert sc.uavs[0].takeoff_s == 8.0 and sc.clutter == ()
    assert sc.ugvs[0].scanner.turret == "rotate"
    assert base.uavs[0].takeoff_s == 10.0
    assert scenario_digest(sc) != scenario_digest(base)
    assert scenario_digest(load_scenario("paper_circle")) == scenario_digest(base)
    assert scenario_digest(base.with_duration(5.0)) != scenario_digest(base)


def test_unknown_key_and_wrong_type_are_the_readers_errors():
    with pytest.raises(ConfigError, match=r"uav\[0\]\.takeof_s: unknown key"):
        load_scenario("paper_circle", [parse_set("uav.uav1.takeof_s=8.0")])
    with pytest.raises(ConfigError, match=r"uav\[0\]\.takeoff_s: expected a number, got .soon."):
        load_scenario("paper_circle", [parse_set("uav.uav1.takeoff_s=soon")])


@pytest.mark.parametrize("command", ["sim", "campaign"])
@pytest.mark.parametrize("setting, named", [("durration_s=3.0", "durration_s: unknown key"),
                                            ("uav.uav1.takeoff_s=[1]", "uav[0].takeoff_s"),
                                            ("uav.uav7.takeoff_s=1", "no entry 'uav7'")])
def test_a_bad_set_is_one_line_before_anything_runs(tmp_path, capsys, command, setting, named):
    out = tmp_path / "out"
    assert main([command, "paper_circle", "--set", setting, "--out", str(out)]) == 2
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and named in err[0] and "Traceback" not in cap.err, cap.err
    assert not out.exists()


def test_an_agent_with_another_resolved_scenario_refuses_to_join(relnav_router, relnav_session):
    """Two agents' sessions, clients of the plugin's router, agree on the epoch only when
    their resolved scenarios agree."""
    from agents.realtime import ScenarioMismatchError, agree_epoch
    from swarm_relnav.bus import RelnavBus

    mine = scenario_digest(load_scenario("paper_circle"))
    theirs = scenario_digest(load_scenario("paper_circle", [parse_set("uav.uav1.takeoff_s=8.0")]))
    a = relnav_session.bus
    b = RelnavBus.open(relnav_router.client_config())
    services = []
    try:
        first, svc = agree_epoch(a.session, "mix", "ugv1", wait_s=0.3, settle_s=0.1,
                                 scenario_sha256=mine)
        services.append(svc)
        with pytest.raises(ScenarioMismatchError, match=f"agent ugv1 .*{mine[:12]}"):
            agree_epoch(b.session, "mix", "uav1", wait_s=0.3, scenario_sha256=theirs)
        same, svc = agree_epoch(b.session, "mix", "uav1", wait_s=0.3, scenario_sha256=mine)
        services.append(svc)
        assert same.epoch_unix_s == first.epoch_unix_s and same.source == "adopted from ugv1"
    finally:
        for svc in services:
            svc.close()
        b.close()
