"""Run outputs: metrics and schema, latency percentiles, trace files, progress, summary."""

import copy
import io
import json
import math
import tracemalloc

import numpy as np
import pytest

from agents.progress import Progress
from agents.summary import summary_table
from swarm_relnav.errors import InputError
from swarm_relnav.sim.metrics import (
    CHI2_3DOF_95,
    SCHEMA,
    LatencyStats,
    MetricsSchemaError,
    UavMetrics,
    UgvMetrics,
    build_metrics,
    reproducible_view,
    validate_metrics,
    write_metrics,
)
from swarm_relnav.sim.trace import FIX_COLUMNS, UAV_COLUMNS, TraceWriter, read_trace
from swarm_relnav.wire import RelativeFix

BUS = {"published": 10, "delivered": 9, "dropped": 1, "decode_errors": 0,
       "latency_p50_ms": 0.4, "latency_p99_ms": 1.2}


def _uav_three_samples() -> UavMetrics:
    """Errors (3,4,0), (0,0,2), (1,0,0) m with P = I: NEES 25, 4, 1."""
    m = UavMetrics(kinds=["radio", "camera"], mode0="none")
    truth = np.array([10.0, 20.0, -5.0])
    for t, e in ((0.0, [3.0, 4.0, 0.0]), (0.1, [0.0, 0.0, 2.0]), (0.2, [1.0, 0.0, 0.0])):
        m.add_sample(t, truth, truth + e, np.eye(3), truth + [30.0, 40.0, -12.0])
    return m


def _doc(uav_order=("uav1", "uav2"), wall_s=2.0) -> dict:
    uavs = {k: _uav_three_samples() for k in uav_order}
    ugv = UgvMetrics()
    ugv.add_fix([1.0, 0.0, 0.0], [0.9, 0.0, 0.0])
    return build_metrics("paper_circle", 7, 50.0, wall_s, uavs, {"ugv1": ugv}, BUS)


def test_uav_metrics_match_hand_computed_values():
    d = _uav_three_samples().to_dict()
    assert d["pos_err_rms_m"] == pytest.approx(math.sqrt((25 + 4 + 1) / 3))
    assert d["pos_err_max_m"] == pytest.approx(5.0)
    assert d["pos_err_final_m"] == pytest.approx(1.0)
    assert d["alt_err_rms_m"] == pytest.approx(math.sqrt(4 / 3))
    assert d["nees_pos_in95_frac"] == pytest.approx(2 / 3)  # 25 > 7.81, 4 and 1 below
    assert d["ins_only_pos_err_final_m"] == pytest.approx(math.sqrt(30**2 + 40**2 + 12**2))
    assert d["ins_only_alt_err_final_m"] == pytest.approx(12.0)
    assert d["samples"] == 3


def test_nees_uses_the_full_covariance():
    m = UavMetrics()
    P = np.array([[4.0, 0.0, 0.0], [0.0, 1.0, 0.5], [0.0, 0.5, 1.0]])
    e = np.array([2.0, 2.0, -2.0])
    assert m.add_sample(0.0, np.zeros(3), e, P) == pytest.approx(e @ np.linalg.inv(P) @ e)
    on_bound = np.array([math.sqrt(CHI2_3DOF_95) * 0.999, 0.0, 0.0])
    m.add_sample(0.1, np.zeros(3), on_bound, np.eye(3))
    # the first NEES is 1 + 12 / 0.75 = 17, the second just under the bound
    assert m.to_dict()["nees_pos_in95_frac"] == pytest.approx(0.5)
    with pytest.raises(InputError, match="P_pos"):
        m.add_sample(0.2, np.zeros(3), e, np.zeros((3, 3)))


def test_timeline_counters_and_kinds():
    m = UavMetrics(kinds=["camera"], mode0="none")
    m.set_mode(0.0, "none")
    m.set_mode(5.0, "radio")
    m.set_mode(6.0, "radio")
    m.set_mode(30.0, "laser")
    m.set_mode(90.0, "radio")
    for k in ("radio", "radio", "laser", "total_station"):
        m.count_fused(k)
    m.count_rejected()
    m.count_reset()
    m.count_reset()
    d = m.to_dict()
    assert d["aiding_timeline"] == [[0.0, "none"], [5.0, "radio"], [30.0, "laser"], [90.0, "radio"]]
    assert d["fixes_fused"] == {"camera": 0, "laser": 1, "radio": 2, "total_station": 1}
    assert (d["fixes_rejected"], d["resets"]) == (1, 2)
    assert set(UavMetrics().to_dict()["fixes_fused"]) == {"laser", "radio"}
    with pytest.raises(InputError, match="mode"):
        m.set_mode(1.0, "Bad Mode")


def test_ugv_metrics_rms_and_bias():
    g = UgvMetrics()
    for _ in range(3):
        g.add_scan()
    g.add_detection(confirmed=True, false=False)
    g.add_detection(confirmed=True, false=True)
    g.add_detection(confirmed=False, false=False)
    g.add_fix([1.1, 0.0, 0.0], [1.0, 0.0, 0.0])
    g.add_fix([1.3, 0.0, 0.0], [1.0, 0.0, 0.0])
    g.add_fix([5.0, 5.0, 5.0], None)
    d = g.to_dict()
    counts = (d["scans"], d["detections"], d["false_detections"], d["fixes_published"])
    assert counts == (3, 2, 1, 3)
    assert d["detection_candidates"] == 3 and d["fixes_with_truth"] == 2
    assert d["fix_err_rms_m"] == pytest.approx(math.sqrt((0.01 + 0.09) / 2))
    assert d["fix_bias_m"] == pytest.approx(0.2)


def test_build_metrics_schema_order_and_values():
    doc = _doc(uav_order=("uav2", "uav1"))
    assert list(doc)[:6] == ["schema", "scenario", "seed", "sim_duration_s", "wall_s",
                             "realtime_factor"]
    assert doc["schema"] == SCHEMA and doc["realtime_factor"] == pytest.approx(25.0)
    assert list(doc["uavs"]) == ["uav1", "uav2"]
    assert list(doc["bus"]) == list(BUS)
    assert list(doc["uavs"]["uav1"])[:11] == [
        "pos_err_rms_m", "pos_err_max_m", "pos_err_final_m", "alt_err_rms_m",
        "ins_only_pos_err_final_m", "ins_only_alt_err_final_m", "nees_pos_in95_frac",
        "fixes_fused", "fixes_rejected", "resets", "aiding_timeline"]
    assert list(doc["ugvs"]["ugv1"])[:6] == ["scans", "detections", "false_detections",
                                            "fixes_published", "fix_err_rms_m", "fix_bias_m"]


def test_undefined_floats_become_null():
    doc = build_metrics("s", 1, 10.0, 0.0, {"uav1": UavMetrics()}, {"ugv1": UgvMetrics()},
                        {**BUS, "latency_p50_ms": math.nan, "latency_p99_ms": None})
    assert doc["realtime_factor"] is None
    assert doc["uavs"]["uav1"]["pos_err_rms_m"] is None
    assert doc["ugvs"]["ugv1"]["fix_bias_m"] is None
    assert doc["bus"]["latency_p50_ms"] is None


@pytest.mark.parametrize("path", [
    ("seed",), ("uavs", "uav1", "pos_err_rms_m"), ("uavs", "uav1", "aiding_timeline"),
    ("ugvs", "ugv1", "fix_bias_m"), ("bus", "latency_p99_ms"), ("bus",),
    ("uavs", "uav1", "fixes_fused", "radio"),
])
def test_validation_names_a_missing_or_renamed_key(path):
    for rename in (False, True):
        doc = copy.deepcopy(_doc())
        block = doc
        for p in path[:-1]:
            block = block[p]
        value = block.pop(path[-1])
        if rename:
            block[path[-1] + "_x"] = value
        with pytest.raises(MetricsSchemaError, match=path[-1]):
            validate_metrics(doc)


@pytest.mark.parametrize("path,value", [
    (("seed",), 7.0), (("seed",), True), (("uavs", "uav1", "resets"), 1.5),
    (("uavs", "uav1", "pos_err_max_m"), "1"), (("uavs", "uav1", "pos_err_max_m"), math.inf),
    (("uavs", "uav1", "aiding_timeline"), [[3.0, "laser"]]),
    (("schema",), "swarm-relnav/metrics/2"),
    (("bus", "dropped"), None),
])
def test_validation_names_a_key_of_the_wrong_type(path, value):
    doc = copy.deepcopy(_doc())
    block = doc
    for p in path[:-1]:
        block = block[p]
    block[path[-1]] = value
    with pytest.raises(MetricsSchemaError, match=path[-1]):
        validate_metrics(doc)
    assert issubclass(MetricsSchemaError, ValueError)


def test_identical_inputs_give_identical_bytes(tmp_path):
    a = write_metrics(tmp_path / "a.json", _doc(("uav1", "uav2"))).read_bytes()
    b = write_metrics(tmp_path / "b.json", _doc(("uav2", "uav1"))).read_bytes()
    assert a == b
    assert json.loads(a) == _doc()
    other = _doc(wall_s=3.0)
    assert reproducible_view(other) == reproducible_view(_doc())
    assert "wall_s" not in reproducible_view(other)
    assert "latency_p50_ms" not in reproducible_view(other)["bus"]


def test_latency_percentiles_match_numpy_within_resolution():
    rng = np.random.default_rng(3)
    lat_s = rng.lognormal(mean=math.log(4e-4), sigma=0.8, size=20000)
    stats = LatencyStats()
    for x in lat_s:
        stats.add(float(x))
    tol = LatencyStats.REL_RESOLUTION / 2 + 1e-9
    for q, got_ms in ((50, stats.p50_ms()), (99, stats.p99_ms())):
        want_ms = 1e3 * np.percentile(lat_s, q, method="inverted_cdf")
        assert abs(got_ms / want_ms - 1.0) <= tol
    other = LatencyStats()
    other.add(-1.0)
    other.merge(stats)
    assert other.count == stats.count + 1
    assert math.isnan(LatencyStats().p50_ms())


def _fix(t: float, target: str, method: str | None) -> RelativeFix:
    return RelativeFix(src="ugv1", seq=int(t * 10), t=t, kind="laser", target=target,
                       p_n=np.array([8.0, 0.1, -5.0]), cov_n=np.diag([0.01, 0.02, 0.03]),
                       rel_g=np.array([8.0, 0.1, -4.5]), obs_p_n=np.array([0.0, 0.0, -0.5]),
                       n_rays=12, n_scans=4, quality=0.75, method=method)


def test_trace_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    rows = rng.normal(size=(2500, 15)) * 100.0
    with TraceWriter(tmp_path) as w:
        for i, r in enumerate(rows):
            uav = "uav1" if i % 2 == 0 else "uav2"
            w.uav_sample(uav, i * 0.05, r[0:3], r[3:6], r[6:9], np.abs(r[9:12]),
                         None if i % 5 == 0 else r[12:15], "laser" if i > 100 else "none",
                         None if i % 7 == 0 else float(abs(r[0])))
        w.fix(_fix(1.0, "uav1", "centroid"), [8.1, 0.0, -5.1])
        w.fix(_fix(2.0, "unknown", None), None)
        w.fusion("uav1", 1.01, "laser", "ugv1", True, 0.7, None, "laser")
        w.fusion("uav2", 2.01, "laser", "ugv1", False, 40.0, "innovation gate: NIS 40.0 > 11.3",
                 "laser")
        w.detection_points("ugv1", 1.0, [[7.9, 0.2], [8.0, 0.3]], [8.0, 0.25])
        w.detection_points("ugv2", 2.0, np.zeros((1, 2)), None)
    tr = read_trace(tmp_path)
    u1 = tr.uavs["uav1"]
    assert set(tr.uavs) == {"uav1", "uav2"} and len(u1) == 1250
    assert u1.dtype.names == UAV_COLUMNS and tr.fixes.dtype.names == FIX_COLUMNS
    even = rows[::2]
    np.testing.assert_allclose(u1["p_true_e_m"], even[:, 1], rtol=1e-9)
    np.testing.assert_allclose(u1["std_d_m"], np.abs(even[:, 11]), rtol=1e-9)
    np.testing.assert_allclose(u1["t_s"], np.arange(0, 2500, 2) * 0.05, rtol=1e-9)
    assert np.isnan(u1["p_ins_n_m"][0]) and u1["p_ins_n_m"][1] == pytest.approx(even[1, 12])
    assert np.isnan(u1["nees_pos"][0]) and u1["aiding"][0] == "none" and u1["aiding"][-1] == "laser"
    f = tr.fixes
    assert list(f["target"]) == ["uav1", "unknown"] and list(f["method"]) == ["centroid", ""]
    assert f["var_e_m2"][0] == pytest.approx(0.02) and f["true_d_m"][0] == pytest.approx(-5.1)
    assert np.isnan(f["true_n_m"][1]) and f["n_rays"][0] == 12 and f["quality"][0] == 0.75
    rejected = tr.fusion["uav2"][0]
    assert rejected["accepted"] == 0 and rejected["reason"] == "innovation gate: NIS 40.0 > 11.3"
    assert tr.fusion["uav1"]["nis"][0] == pytest.approx(0.7)
    assert len(tr.detections["ugv1"]) == 2 and tr.detections["ugv1"]["target_y_s_m"][1] == 0.25
    assert np.isnan(tr.detections["ugv2"]["target_x_s_m"][0])


def test_trace_rejects_bad_input(tmp_path):
    w = TraceWriter(tmp_path)
    with pytest.raises(InputError, match="p_est_n"):
        w.uav_sample("uav1", 0.0, np.zeros(3), np.zeros(2), np.zeros(3), np.ones(3), None,
                     "none", None)
    with pytest.raises(InputError, match="pts_s"):
        w.detection_points("ugv1", 0.0, np.zeros(4), None)
    with pytest.raises(InputError, match="reason"):
        w.fusion("uav1", 0.0, "laser", "ugv1", False, 1.0, "a,b", "laser")
    with pytest.raises(InputError, match="reason"):
        w.fusion("uav1", 0.0, "laser", "ugv1", False, 1.0, "x" * 65, "laser")
    w.close()
    with pytest.raises(InputError, match="closed"):
        w.fusion("uav1", 0.0, "laser", "ugv1", True, 1.0, None, "laser")
    (tmp_path / "trace_fusion.csv").write_text("t_s,uav\n")
    with pytest.raises(InputError, match="header"):
        read_trace(tmp_path)


def _held_bytes_after(n: int, tmp_path) -> int:
    """Traced memory held by a TraceWriter and a UavMetrics after n samples each."""
    truth, est, std, P = np.zeros(3), np.full(3, 0.1), np.full(3, 0.2), np.eye(3) * 0.04
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        w = TraceWriter(tmp_path / str(n))
        m = UavMetrics()
        for i in range(n):
            t = i * 0.1
            w.uav_sample("uav1", t, truth, est, truth, std, None, "laser", 0.5)
            m.add_sample(t, truth, est, P)
            m.set_mode(t, "laser")
        held = tracemalloc.get_traced_memory()[0] - base
        w.close()
        return held
    finally:
        tracemalloc.stop()


def test_memory_does_not_grow_with_sample_count(tmp_path):
    small = _held_bytes_after(2_000, tmp_path)
    large = _held_bytes_after(20_000, tmp_path)
    assert large - small < 64 * 1024, (small, large)


class _Tty(io.StringIO):
    def __init__(self, tty: bool) -> None:
        super().__init__()
        self._tty = tty

    def isatty(self) -> bool:
        return self._tty


def test_progress_auto_disable_and_throttle():
    quiet = _Tty(tty=False)
    p = Progress(50.0, stream=quiet)
    p.update(10.0)
    p.close()
    assert not p.enabled and quiet.getvalue() == ""

    now = [0.0]
    out = _Tty(tty=True)
    p = Progress(50.0, stream=out, show_after_s=1.0, clock=lambda: now[0])
    for wall, sim in ((0.5, 10.0), (1.2, 24.0), (1.25, 25.0), (1.6, 32.0)):
        now[0] = wall
        p.update(sim)
    # nothing before 1 s of wall time; the update 0.05 s after a draw is skipped
    assert out.getvalue().count("\r") == 2
    assert "32.0/50.0 s sim" in out.getvalue() and " 64.0 %" in out.getvalue()
    assert "20.0x real time" in out.getvalue() and "ETA 0:00:01" in out.getvalue()
    p.close()
    assert out.getvalue().endswith("\n")
    with pytest.raises(InputError, match="total_s"):
        Progress(0.0)


def test_summary_table_rows_and_paper_block():
    doc = _doc()
    text = summary_table(doc, paper=False)
    assert "uav1" in text and "uav2" in text and "ugv1" in text and "Comparison" not in text
    assert f"{math.sqrt(10):.2f}" in text and "radio 0" in text and "camera 0" in text
    paper = summary_table(doc, paper=True)
    assert "~139 m" in paper and "~54 m" in paper and "0.1-0.42 m" in paper
    assert f"{math.sqrt(30**2 + 40**2 + 12**2):.1f} m (uav1)" in paper
    doc["uavs"]["uav1"]["pos_err_rms_m"] = None
    assert summary_table(doc).splitlines()[5].split()[1] == "-"
