"""Scenario files: TOML, every key with its unit in its name, converted to SI once here.

A scenario is everything every process of a run loads identically: the
swarm origin, the world (ground, clutter), each agent's truth (trajectory,
sensor errors) and configuration, the radio system, and the clock. Built-in
scenarios (`BUILTIN`) ship inside the package; a path to any TOML file works too.

Every table, the library's included (``[ugv.scanner.detector]``, ``[uav.aiding]``,
``[radio.ranging]``, ``[uav.mavlink]``, ...), is read by `swarm_relnav.config.read_config`
when the scenario loads: the same unit rule for every key (``phi0_deg`` and
``lambda_deg`` alike), unknown keys are errors naming the file and the dotted key.
`load_scenario` is `read_scenario_file` (TOML -> dict) followed by `scenario_from_table`
(dict -> validated `Scenario`); `scenario_table` is the inverse, which
`write_resolved_scenario` writes into every run folder. See docs/scenarios.md.
"""

from __future__ import annotations

import hashlib
import math
import os
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from swarm_relnav.aiding import AidingConfig
from swarm_relnav.config import Where, dumps, param, read_config, to_table
from swarm_relnav.errors import ConfigError
from swarm_relnav.laser import BeamModel
from swarm_relnav.laser.crossing import CrossingConfig
from swarm_relnav.laser.detect import DetectorConfig
from swarm_relnav.radio import LeapfrogSchedule, MultilatConfig, RadioFault, RangingConfig

from .layout import expand_groups
from .overrides import Override, apply_overrides
from .reach import orbit_max_distance_m

__all__ = [
    "BUILTIN", "Scenario", "UavSpec", "UgvSpec", "BeaconSpec", "ScannerSpec", "BoxSpec",
    "RadioSpec", "ScheduleSpec", "OrbitPath", "load_scenario", "resolve_scenario",
    "read_scenario_file", "scenario_from_table", "scenario_table", "scenario_digest",
    "write_resolved_scenario",
    "RESOLVED_NAME",
]

BUILTIN = ("paper_circle", "turret_tracking", "leapfrog_fallback", "swarm_large", "swarm_huge")
RESOLVED_NAME = "scenario.resolved.toml"
_DEG = math.pi / 180.0
#: The model centre's in-plane spread of the simulator's rovers (m). It stands for the
#: airframe's difference from the cuboid the fit assumes (`DetectorConfig.model_spread_m`,
#: 0.03 m for real airframes). The simulator's UAVs are that cuboid; what is left is the
#: fit's scatter beyond its own covariance: the in-plane error is 0.017 / 0.010 m RMS per
#: fix in a paper flight like `tests/test_detect_centre.py`'s (3 cm range noise), whose
#: in-plane NEES with a 0.01 m spread is 0.7-0.9 of its expected 2; 0.015 m keeps a margin.
SIM_MODEL_SPREAD_M = 0.015
_IMU_MODELS = ("adis16488", "perfect")


@dataclass(frozen=True)
class BoxSpec:
    """A clutter box: centre (m, n), edge lengths (m), heading (rad)."""

    centre_n_m: tuple[float, float, float] = param()
    size_m: tuple[float, float, float] = param(above=0.0)
    yaw_rad: float = param(0.0)


@dataclass(frozen=True)
class ScannerSpec:
    """The UGV's laser scanner on its turret (angles in rad; the file may give them in deg).

    ``beam`` None: exact ranges (the file's ``beam = { exact = true }``). ``detector``'s
    ``ground_d_m`` defaults to the world's ground.
    """

    CONFIG_ALIASES: ClassVar[Mapping[str, str]] = {
        "assoc_min_std_m": "detector.state_min_std_m"}

    preset: str = param("paper", choices=("paper", "utm30lx"))
    lever_arm_b_m: tuple[float, float, float] = param((0.0, 0.0, -0.4))
    turret: str = param("fixed", choices=("fixed", "rotate", "track"))
    phi0_rad: float = param(0.0)
    rate_rad_s: float = param(0.0)                     # "rotate": constant turret rate
    slew_rad_s: float = param(180.0 * _DEG, above=0.0)  # "track": maximum turret rate
    dither_rad: float = param(0.0, min_value=0.0)      # "track": sweep about the aim point
    dither_hz: float = param(2.0, above=0.0)
    encoder_std_rad: float = param(0.03 * _DEG, min_value=0.0)
    beam: BeamModel | None = field(default_factory=BeamModel)
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    crossing: CrossingConfig = field(default_factory=CrossingConfig)
    publish_scans: bool = False


@dataclass(frozen=True)
class UgvSpec:
    id: str = param(agent_id=True)
    position_n_m: tuple[float, float, float] = param()
    yaw_rad: float = param(0.0)
    motion: str = param("fixed", choices=("fixed", "circle"))
    circle_radius_m: float = param(10.0, above=0.0)
    speed_m_s: float = param(0.0, min_value=0.0)
    pos_std_m: float = param(0.02, min_value=0.0)     # the rover's own pose uncertainty
    att_std_rad: float = param(0.1 * _DEG, min_value=0.0)
    scanner: ScannerSpec = field(default_factory=ScannerSpec)


@dataclass(frozen=True)
class OrbitPath:
    """``[uav.path] type = "orbit"``: `swarm_relnav.sim.trajectory.paper_flight`'s parameters."""

    type: str = param(choices=("orbit",))
    centre_n_m: tuple[float, float, float] = param((0.0, 0.0, 0.0))
    takeoff_radius_m: float = param(2.0, above=0.0)
    circle_radius_m: float = param(8.0, above=0.0)
    speed_m_s: float = param(5.0, above=0.0)
    ground_height_m: float = param(0.125, min_value=0.0)
    height0_m: float = param(2.0, min_value=0.0)
    height1_m: float = param(12.0, min_value=0.0)
    azimuth0_rad: float = param(0.0)
    transition_s: float = param(4.0, above=0.0)
    ramp_s: float = param(2.0, above=0.0)
    clockwise: bool = True
    climb_s: float = param(0.0, min_value=0.0)
    spin_s: float = param(0.0, min_value=0.0)


@dataclass(frozen=True)
class _Imu:
    model: str = param("adis16488", choices=_IMU_MODELS)
    rate_hz: float = param(200.0, above=0.0)


@dataclass(frozen=True)
class UavSpec:
    id: str = param(agent_id=True)
    path: dict = param()              # `OrbitPath` fields (SI) by name, "type" first
    imu_model: str = param()
    imu_rate_hz: float = param()
    aiding: AidingConfig = field(default_factory=AidingConfig)
    init_pos_std_m: float = param(0.05, above=0.0)
    init_vel_std_m_s: float = param(0.05, above=0.0)
    # about north, east, down (down = heading); the file may give one number for all
    init_att_std_rad: tuple[float, float, float] = param((2.0 * _DEG,) * 3, above=0.0)
    state_rate_hz: float = param(10.0, above=0.0)
    size_m: tuple[float, float, float] = param((0.6, 0.6, 0.25), above=0.0)
    takeoff_s: float = param(10.0, min_value=0.0)  # on the ground (zero-velocity updates) before
    # `agent uav`'s autopilot link, a `swarm_relnav.mavlink.BridgeConfig` or None;
    # `--mavlink URL` wins (read only when the table is there: pymavlink loads slowly)
    mavlink: object = None


@dataclass(frozen=True)
class BeaconSpec:
    id: str = param(agent_id=True)
    position_n_m: tuple[float, float, float] = param()
    pos_std_m: float = param(0.05, min_value=0.0)


@dataclass(frozen=True)
class ScheduleSpec:
    """``[radio.schedule]``: the `LeapfrogSchedule` parameters (validated by building one)."""

    groups: tuple[tuple[str, ...], ...] = param()
    period_s: float | None = None
    fixed_anchors: tuple[str, ...] = ()
    t0_s: float = param(0.0)

    def __post_init__(self) -> None:
        self.build()

    def build(self) -> LeapfrogSchedule:
        """A fresh schedule (it keeps state as goal reports arrive)."""
        return LeapfrogSchedule(self.groups, self.period_s, fixed_anchors=self.fixed_anchors,
                                t0_s=self.t0_s)


@dataclass(frozen=True)
class RadioSpec:
    enabled: bool = False
    host: str = ""                    # a [[beacon]] id; default the first beacon
    ranging: RangingConfig = field(default_factory=RangingConfig)
    schedule: ScheduleSpec | None = None
    multilat: MultilatConfig = field(default_factory=MultilatConfig)
    faults: tuple[RadioFault, ...] = ()


@dataclass(frozen=True)
class _Head:
    duration_s: float = param(above=0.0, max_value=7 * 24 * 3600.0)   # total simulated time
    name: str = param("", agent_id=True)     # it names the run's folder
    description: str = ""
    nominal_duration_s: float = param(0.0, min_value=0.0)   # trajectories; 0 = duration_s
    step_s: float = param(0.025, above=0.0)
    seed: int = param(1, min_value=0)
    swarm: str = param("default", agent_id=True)
    paper_comparison: bool = False


@dataclass(frozen=True)
class _Origin:
    lat_deg: float = param(min_value=-90.0, max_value=90.0)
    lon_deg: float = param()
    h_m: float = param()


@dataclass(frozen=True)
class _World:
    ground_d_m: float | None = param(0.0)     # None (``false`` in the file): no ground
    clutter: tuple[BoxSpec, ...] = ()


@dataclass(frozen=True)
class Scenario:
    name: str
    source: str = field(compare=False)
    description: str
    origin_lla: tuple[float, float, float]
    duration_s: float                # total simulated time
    step_s: float
    seed: int
    swarm: str
    ground_d_m: float | None
    clutter: tuple[BoxSpec, ...]
    ugvs: tuple[UgvSpec, ...]
    uavs: tuple[UavSpec, ...]
    beacons: tuple[BeaconSpec, ...]
    radio: RadioSpec
    paper_comparison: bool
    nominal_duration_s: float = 0.0   # the file's duration: trajectories follow it

    def __post_init__(self) -> None:
        if not self.nominal_duration_s:
            object.__setattr__(self, "nominal_duration_s", self.duration_s)

    @property
    def agent_ids(self) -> list[str]:
        return [a.id for a in (*self.ugvs, *self.uavs, *self.beacons)]

    def with_duration(self, duration_s: float) -> Scenario:
        """The same scenario run for another time; the trajectories stay those of the file."""
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise ConfigError(f"--duration must be > 0 s, got {duration_s}")
        return replace(self, duration_s=float(duration_s))


def resolve_scenario(name_or_path: str) -> Path:
    """Path of a built-in scenario by name, or the given file path."""
    if name_or_path in BUILTIN:
        ref = resources.files("agents").joinpath("scenarios", f"{name_or_path}.toml")
        with resources.as_file(ref) as p:
            return Path(p)
    path = Path(name_or_path)
    if path.is_dir():
        raise ConfigError(f"scenario {name_or_path}: is a folder; give a scenario file (.toml) "
                          "or a built-in name")
    if not path.is_file():
        raise ConfigError(f"no scenario named {name_or_path!r}: not a built-in "
                          f"({', '.join(BUILTIN)}) and no such file")
    return path


def read_scenario_file(name_or_path: str) -> tuple[dict, Path]:
    """The TOML table of a scenario (by built-in name or path) and the file's path."""
    path = resolve_scenario(name_or_path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8")), path
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path.name}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path.name}: cannot read: {exc}") from None


def load_scenario(name_or_path: str, overrides: Iterable[Override] = ()) -> Scenario:
    """Read and validate a scenario (see the module docstring).

    ``overrides`` (`agents.overrides.Override`, e.g. from ``--set``) are applied to
    the file's table before it is validated, with its groups written out first
    (`expand_groups`), so a key names a group's member by its id (``uav.uav33.takeoff_s``).
    """
    data, path = read_scenario_file(name_or_path)
    overrides = tuple(overrides)
    if overrides:
        data = expand_groups(data, path.name)[0]
    return scenario_from_table(apply_overrides(data, overrides), path.name, str(path))


_TABLES = ("origin", "world", "imu", "ugv", "uav", "beacon", "radio")


def _table(data: Mapping, key: str, where: Where, required: bool = False) -> Mapping:
    v = data.get(key)
    if v is None:
        if required:
            raise ConfigError(f"{where.key(key)}: missing")
        return {}
    if not isinstance(v, Mapping):
        raise ConfigError(f"{where.key(key)}: expected a table, got {v!r}")
    return v


def _array(data: Mapping, key: str, where: Where) -> list[Mapping]:
    v = data.get(key, [])
    if not isinstance(v, list) or not all(isinstance(x, Mapping) for x in v):
        raise ConfigError(f"{where.key(key)}: expected an array of tables ([[{key}]])")
    return v


def scenario_from_table(data: Mapping[str, Any], fname: str, source: str = "") -> Scenario:
    """Validate a scenario's TOML table (``fname`` names the file in every error)."""
    top = Where(fname)
    data, origins = expand_groups(data, fname)
    head = read_config(_Head, {k: v for k, v in data.items() if k not in _TABLES}, top,
                       defaults={"name": Path(fname).stem})
    o = read_config(_Origin, _table(data, "origin", top, required=True), top.sub("origin"))
    world_table = dict(_table(data, "world", top))
    if world_table.get("ground_d_m") is False:
        world_table["ground_d_m"] = None
    world = read_config(_World, world_table, top.sub("world"))
    imu = read_config(_Imu, _table(data, "imu", top), top.sub("imu"))

    seen: set[str] = set()

    def unique(spec, where: Where):
        if spec.id in seen:
            raise ConfigError(f"{where.key('id')}: duplicate agent id {spec.id!r}")
        seen.add(spec.id)
        return spec

    scanner = ScannerSpec(detector=replace(ScannerSpec().detector, ground_d_m=world.ground_d_m,
                                           model_spread_m=SIM_MODEL_SPREAD_M))

    def members(role: str) -> list[tuple[Mapping, Where]]:
        # A group's members are named by the file's table of the group (`expand_groups`).
        return list(zip(_array(data, role, top), origins[role], strict=True))

    ugvs = tuple(unique(_ugv(t, w, scanner), w) for t, w in members("ugv"))
    uavs = tuple(unique(_uav(t, w, imu), w) for t, w in members("uav"))
    beacons = tuple(unique(read_config(BeaconSpec, t, w), w) for t, w in members("beacon"))
    if not uavs:
        raise ConfigError(f"{top.key('uav')}: a scenario needs at least one [[uav]]")

    rw = top.sub("radio")
    radio = read_config(RadioSpec, _table(data, "radio", top), rw,
                        defaults={"host": beacons[0].id if beacons else ""})
    if radio.enabled and radio.host not in {b.id for b in beacons}:
        raise ConfigError(f"{rw.key('host')}: radio host {radio.host!r} is not a [[beacon]] id")
    if radio.enabled and radio.schedule is None:
        raise ConfigError(f"{rw.key('schedule')}: missing (the radio is enabled)")
    listed = {u.id for u, t in zip(uavs, _array(data, "uav", top), strict=True)
              if "radio" in _table(t, "aiding", top).get("kinds", ())}
    _check_radio_service(uavs, beacons, radio, listed, top)
    return Scenario(head.name, source, head.description, (o.lat_deg, o.lon_deg, o.h_m),
                    head.duration_s, head.step_s, head.seed, head.swarm, world.ground_d_m,
                    world.clutter, ugvs, uavs, beacons, radio, head.paper_comparison,
                    head.nominal_duration_s)


def _check_radio_service(uavs: Sequence[UavSpec], beacons: Sequence[BeaconSpec],
                         radio: RadioSpec, listed: set[str], top: Where) -> None:
    """Every UAV that lists radio in its aiding is a mover the radio can serve.

    A UAV whose ``[uav.aiding] kinds`` in the file (``listed``: their ids) names
    ``radio`` must be in a ``[radio.schedule]`` group, else it would wait for fixes
    nobody sends (a UAV left with the default kinds is not checked: it runs on what
    comes). With one group (every mover moves in every
    leg, the fixed anchors are all its anchors) each mover must have ``min_anchors``
    fixed anchors within ``max_range_m`` along its whole path, or it would go
    unserved where it flies. With several leap-frog groups the movers range to the
    other groups' members too, whose positions over time the load does not bound.
    The ranging model has no airtime limit: the rate is served for any number of movers.
    """
    rw = top.sub("radio")
    members = set(radio.schedule.build().members) if radio.enabled else set()
    for u in uavs:
        if u.id in listed and u.id not in members:
            where = "the radio is not enabled" if not radio.enabled else \
                "[radio.schedule] groups"
            raise ConfigError(f"{top}: uav {u.id}: its aiding lists radio but it is in no "
                              f"radio group ({where})")
    if not radio.enabled or len(radio.schedule.groups) != 1:
        return
    anchors = {b.id: b.position_n_m for b in beacons if b.id in radio.schedule.fixed_anchors}
    need = radio.multilat.min_anchors
    max_m = radio.ranging.max_range_m
    unserved = []
    for u in uavs:
        if u.id not in radio.schedule.groups[0]:
            continue
        reach = sum(orbit_max_distance_m(u.path, p) <= max_m for p in anchors.values())
        if reach < need:
            unserved.append(f"{u.id} ({reach})")
    if unserved:
        shown = ", ".join(unserved[:6]) + (f" and {len(unserved) - 6} more"
                                           if len(unserved) > 6 else "")
        raise ConfigError(
            f"{rw.key('schedule')}: the radio cannot serve {len(unserved)} of its movers: "
            f"{shown} (in brackets: fixed anchors within ranging.max_range_m = {max_m:g} m "
            f"along the whole path; multilat.min_anchors = {need} are needed)")


def _ugv(t: Mapping, where: Where, scanner: ScannerSpec) -> UgvSpec:
    t = dict(t)
    s = t.get("scanner")
    if isinstance(s, Mapping) and isinstance(s.get("beam"), Mapping) and "exact" in s["beam"]:
        beam = dict(s["beam"])
        exact = beam.pop("exact")
        bw = where.sub("scanner").sub("beam")
        if not isinstance(exact, bool):
            raise ConfigError(f"{bw.key('exact')}: expected true or false, got {exact!r}")
        if exact and beam:
            raise ConfigError(f"{bw.key(next(iter(beam)))}: unknown key (exact = true takes "
                              "no other keys)")
        t["scanner"] = {**s, "beam": None if exact else beam}
    return read_config(UgvSpec, t, where, defaults={"scanner": scanner})


def _uav(t: Mapping, where: Where, imu: _Imu) -> UavSpec:
    t = dict(t)
    if "path" not in t:
        raise ConfigError(f"{where.key('path')}: missing")
    path = asdict(read_config(OrbitPath, t.pop("path"), where.sub("path")))
    own_imu = read_config(_Imu, t.pop("imu", {}), where.sub("imu"), defaults=imu)
    aiding = AidingConfig.from_mapping(t.pop("aiding", {}), where.sub("aiding"))
    mavlink = None
    if "mavlink" in t:
        from swarm_relnav.mavlink import BridgeConfig

        mavlink = BridgeConfig.from_mapping(t.pop("mavlink"), where.sub("mavlink"))
    for key in ("init_att_std_deg", "init_att_std_rad"):
        v = t.get(key)
        if isinstance(v, int | float) and not isinstance(v, bool):
            t[key] = [v] * 3
    return read_config(UavSpec, t, where, given={
        "path": path, "imu_model": own_imu.model, "imu_rate_hz": own_imu.rate_hz,
        "aiding": aiding, "mavlink": mavlink})


def scenario_table(sc: Scenario) -> dict[str, Any]:
    """``sc`` as a scenario TOML table with every key set (`scenario_from_table`'s inverse).

    Values are in the file's units (angles in degrees where they read back exactly);
    loading the table gives a `Scenario` equal to ``sc``.
    """
    head = _Head(sc.duration_s, sc.name, sc.description, sc.nominal_duration_s, sc.step_s,
                 sc.seed, sc.swarm, sc.paper_comparison)
    ugvs = []
    for u in sc.ugvs:
        row = to_table(u)
        if u.scanner.beam is None:
            row["scanner"]["beam"] = {"exact": True}
        ugvs.append(row)
    uavs = []
    for u in sc.uavs:
        row = to_table(u)
        row["path"] = to_table(u.path)
        row["imu"] = {"model": row.pop("imu_model"), "rate_hz": row.pop("imu_rate_hz")}
        row["aiding"] = u.aiding.to_mapping()
        uavs.append(row)
    lat, lon, h = sc.origin_lla
    world = to_table(_World(sc.ground_d_m, sc.clutter))
    world.setdefault("ground_d_m", False)
    return {**to_table(head), "origin": {"lat_deg": lat, "lon_deg": lon, "h_m": h},
            "world": world, "ugv": ugvs, "uav": uavs,
            "beacon": [to_table(b) for b in sc.beacons], "radio": to_table(sc.radio)}


def scenario_digest(sc: Scenario) -> str:
    """SHA-256 (hex) of ``sc`` resolved: the TOML text of `scenario_table`, every key set."""
    return hashlib.sha256(dumps(scenario_table(sc)).encode()).hexdigest()


def write_resolved_scenario(sc: Scenario, out_dir: Path | str) -> Path:
    """Write ``out_dir/scenario.resolved.toml``: the run's scenario with every key set."""
    path = Path(out_dir) / RESOLVED_NAME
    text = dumps(scenario_table(sc), comment=(
        f"Scenario {sc.name!r} as this run used it: every key with its value.\n"
        "swarm-relnav sim scenario.resolved.toml reproduces the run."))
    # Every agent process of a run writes the same file: each replaces it whole.
    tmp = path.with_name(f".{RESOLVED_NAME}.{os.getpid()}")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
    return path


def scenario_rng(sc: Scenario, seed: int, stream: str) -> np.random.Generator:
    """A deterministic random stream for one named consumer (agent id and purpose)."""
    key = [seed] + [ord(c) for c in f"{sc.name}/{stream}"]
    return np.random.default_rng(np.random.SeedSequence(key))
