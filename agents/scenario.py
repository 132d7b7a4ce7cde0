"""Scenario files: TOML, every key with its unit in its name, converted to SI once here.

A scenario is everything every process of a run loads identically: the
swarm origin, the world (ground, clutter), each agent's truth (trajectory,
sensor errors) and configuration, the radio system, and the clock. Built-in
scenarios (`BUILTIN`) ship inside the package; a path to any TOML file works too.
Unknown keys are errors naming the file and the key.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from swarm_relnav.errors import ConfigError
from swarm_relnav.wire import valid_id

from .config_reader import Table

__all__ = [
    "BUILTIN", "Scenario", "UavSpec", "UgvSpec", "BeaconSpec", "ScannerSpec", "BoxSpec",
    "RadioSpec", "load_scenario", "resolve_scenario",
]

BUILTIN = ("paper_circle", "turret_tracking", "leapfrog_fallback", "swarm_large")
_DEG = math.pi / 180.0


@dataclass(frozen=True)
class BoxSpec:
    """A clutter box: centre (m, n), edge lengths (m), heading (rad)."""

    centre_n_m: tuple[float, float, float]
    size_m: tuple[float, float, float]
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class ScannerSpec:
    """The UGV's laser scanner on its turret."""

    preset: str = "paper"
    lever_arm_b_m: tuple[float, float, float] = (0.0, 0.0, -0.4)
    turret: str = "fixed"          # "fixed", "rotate" or "track"
    phi0_rad: float = 0.0
    rate_rad_s: float = 0.0         # "rotate": constant turret rate
    slew_rad_s: float = 3.0         # "track": maximum turret rate
    dither_rad: float = 0.0         # "track": sweep amplitude about the aim point
    dither_hz: float = 2.0
    encoder_std_rad: float = 0.0005
    beam: dict = field(default_factory=dict)   # BeamModel keyword arguments; {} = default
    detector: dict = field(default_factory=dict)
    crossing: dict = field(default_factory=dict)   # swarm_relnav.laser.crossing.CrossingConfig
    assoc_min_std_m: float = 0.5
    publish_scans: bool = False


@dataclass(frozen=True)
class UgvSpec:
    id: str
    position_n_m: tuple[float, float, float]
    yaw_rad: float
    motion: str                      # "fixed" or "circle"
    circle_radius_m: float
    speed_m_s: float
    pos_std_m: float                 # the rover's own pose uncertainty
    att_std_rad: float
    scanner: ScannerSpec


@dataclass(frozen=True)
class UavSpec:
    id: str
    path: dict                       # {"type": ..., parameters in SI}
    imu_model: str
    imu_rate_hz: float
    aiding: dict                     # table for swarm_relnav.aiding.AidingConfig
    init_pos_std_m: float
    init_vel_std_m_s: float
    init_att_std_rad: tuple[float, float, float]   # about north, east, down (down = heading)
    state_rate_hz: float
    size_m: tuple[float, float, float]
    takeoff_s: float                 # on the ground (zero-velocity updates) before this


@dataclass(frozen=True)
class BeaconSpec:
    id: str
    position_n_m: tuple[float, float, float]
    pos_std_m: float


@dataclass(frozen=True)
class RadioSpec:
    enabled: bool
    host: str
    ranging: dict
    schedule: dict
    multilat: dict
    faults: tuple[dict, ...]


@dataclass(frozen=True)
class Scenario:
    name: str
    source: str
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
    raw: dict = field(repr=False, compare=False, default_factory=dict)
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
        return _replace(self, duration_s=float(duration_s))


def _replace(obj, **kw):
    from dataclasses import replace

    return replace(obj, **kw)


def resolve_scenario(name_or_path: str) -> Path:
    """Path of a built-in scenario by name, or the given file path."""
    if name_or_path in BUILTIN:
        ref = resources.files("agents").joinpath("scenarios", f"{name_or_path}.toml")
        with resources.as_file(ref) as p:
            return Path(p)
    path = Path(name_or_path)
    if not path.is_file():
        raise ConfigError(f"no scenario named {name_or_path!r}: not a built-in "
                          f"({', '.join(BUILTIN)}) and no such file")
    return path


def load_scenario(name_or_path: str) -> Scenario:
    """Read and validate a scenario (see the module docstring)."""
    path = resolve_scenario(name_or_path)
    fname = path.name
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{fname}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{fname}: cannot read: {exc}") from None
    top = Table(data, fname)
    sc = _parse(top, fname, str(path))
    top.done()
    return _replace(sc, raw=data)


def _agent_id(t: Table, seen: set[str]) -> str:
    aid = t.string("id")
    if not valid_id(aid):
        raise t.error("id", f"{aid!r} is not a valid id ([A-Za-z0-9_-]{{1,32}})")
    if aid in seen:
        raise t.error("id", f"duplicate agent id {aid!r}")
    seen.add(aid)
    return aid


def _parse(top: Table, fname: str, source: str) -> Scenario:
    name = top.string("name", Path(fname).stem)
    description = top.string("description", "")
    duration_s = top.number("duration_s", above=0.0)
    step_s = top.number("step_s", 0.025, above=0.0)
    seed = top.integer("seed", 1, min_value=0)
    swarm = top.string("swarm", "default")
    if not valid_id(swarm):
        raise top.error("swarm", f"{swarm!r} is not a valid id")
    paper = top.boolean("paper_comparison", False)
    o = top.table("origin", required=True)
    lat, lon, h = o.number("lat_deg"), o.number("lon_deg"), o.number("h_m")
    if not -90.0 <= lat <= 90.0:
        raise o.error("lat_deg", f"must be in [-90, 90], got {lat}")
    o.done()

    w = top.table("world")
    ground = w.raw("ground_d_m", 0.0)
    if ground is not None and ground is not False:
        ground = w.number("ground_d_m", 0.0)
    else:
        ground = None
    clutter = []
    for b in w.tables("clutter"):
        clutter.append(BoxSpec(b.vector("centre_n_m", 3), b.vector("size_m", 3),
                               b.number("yaw_deg", 0.0) * _DEG))
        if min(clutter[-1].size_m) <= 0:
            raise b.error("size_m", "edge lengths must be > 0")
        b.done()
    w.done()

    imu_defaults = top.table("imu")
    imu_model = imu_defaults.string("model", "adis16488", choices=("adis16488", "perfect"))
    imu_rate = imu_defaults.number("rate_hz", 200.0, above=0.0)
    imu_defaults.done()

    seen: set[str] = set()
    ugvs = tuple(_ugv(t, seen) for t in top.tables("ugv"))
    uavs = tuple(_uav(t, seen, imu_model, imu_rate) for t in top.tables("uav"))
    beacons = []
    for t in top.tables("beacon"):
        beacons.append(BeaconSpec(_agent_id(t, seen), t.vector("position_n_m", 3),
                                  t.number("pos_std_m", 0.05, min_value=0.0)))
        t.done()
    if not uavs:
        raise top.error("uav", "a scenario needs at least one [[uav]]")

    r = top.table("radio")
    radio = RadioSpec(
        enabled=r.boolean("enabled", False),
        host=r.string("host", beacons[0].id if beacons else ""),
        ranging=r.mapping("ranging"),
        schedule=r.mapping("schedule"),
        multilat=r.mapping("multilat"),
        faults=r.mappings("faults"),
    )
    if radio.enabled and radio.host not in {b.id for b in beacons}:
        raise r.error("host", f"radio host {radio.host!r} is not a [[beacon]] id")
    r.done()
    return Scenario(name, source, description, (lat, lon, h), duration_s, step_s, seed, swarm,
                    ground, tuple(clutter), ugvs, uavs, tuple(beacons), radio, paper)


def _ugv(t: Table, seen: set[str]) -> UgvSpec:
    aid = _agent_id(t, seen)
    s = t.table("scanner")
    scanner = ScannerSpec(
        preset=s.string("preset", "paper", choices=("paper", "utm30lx")),
        lever_arm_b_m=s.vector("lever_arm_b_m", 3, (0.0, 0.0, -0.4)),
        turret=s.string("turret", "fixed", choices=("fixed", "rotate", "track")),
        phi0_rad=s.number("phi0_deg", 0.0) * _DEG,
        rate_rad_s=s.number("rate_deg_s", 0.0) * _DEG,
        slew_rad_s=s.number("slew_deg_s", 180.0, above=0.0) * _DEG,
        dither_rad=s.number("dither_deg", 0.0, min_value=0.0) * _DEG,
        dither_hz=s.number("dither_hz", 2.0, above=0.0),
        encoder_std_rad=s.number("encoder_std_deg", 0.03, min_value=0.0) * _DEG,
        beam=s.mapping("beam"),
        detector=s.mapping("detector"),
        crossing=s.mapping("crossing"),
        assoc_min_std_m=s.number("assoc_min_std_m", 0.5, min_value=0.0),
        publish_scans=s.boolean("publish_scans", False),
    )
    s.done()
    motion = t.string("motion", "fixed", choices=("fixed", "circle"))
    spec = UgvSpec(
        id=aid,
        position_n_m=t.vector("position_n_m", 3),
        yaw_rad=t.number("yaw_deg", 0.0) * _DEG,
        motion=motion,
        circle_radius_m=t.number("circle_radius_m", 10.0, above=0.0),
        speed_m_s=t.number("speed_m_s", 0.0, min_value=0.0),
        pos_std_m=t.number("pos_std_m", 0.02, min_value=0.0),
        att_std_rad=t.number("att_std_deg", 0.1, min_value=0.0) * _DEG,
        scanner=scanner,
    )
    t.done()
    return spec


_PATH_KEYS: dict[str, dict[str, Any]] = {
    # type -> {key: (default, scale to SI)}
    # swarm_relnav.sim.trajectory.paper_flight: take-off beside the centre, circles
    "orbit": {"centre_n_m": ((0.0, 0.0, 0.0), None), "takeoff_radius_m": (2.0, 1.0),
              "circle_radius_m": (8.0, 1.0), "speed_m_s": (5.0, 1.0),
              "ground_height_m": (0.125, 1.0), "height0_m": (2.0, 1.0),
              "height1_m": (12.0, 1.0), "azimuth0_deg": (0.0, _DEG),
              "transition_s": (4.0, 1.0), "ramp_s": (2.0, 1.0), "clockwise": (True, None),
              "climb_s": (0.0, 1.0), "spin_s": (0.0, 1.0)},
}


_PATH_BOUNDS = {
    "takeoff_radius_m": "positive", "circle_radius_m": "positive", "speed_m_s": "positive",
    "transition_s": "positive", "ramp_s": "positive", "ground_height_m": "non-negative",
    "height0_m": "non-negative", "height1_m": "non-negative", "climb_s": "non-negative",
    "spin_s": "non-negative",
}


def _uav(t: Table, seen: set[str], imu_model: str, imu_rate: float) -> UavSpec:
    aid = _agent_id(t, seen)
    p = t.table("path", required=True)
    kind = p.string("type", choices=tuple(_PATH_KEYS))
    path: dict[str, Any] = {"type": kind}
    for key, (default, scale) in _PATH_KEYS[kind].items():
        if key.endswith("_n_m"):
            path[key] = p.vector(key, 3, default)
        elif isinstance(default, bool):
            path[key] = p.boolean(key, default)
        else:
            si = key.replace("_deg", "_rad")
            bound = _PATH_BOUNDS.get(key)
            if bound == "positive":
                path[si] = p.number(key, default, above=0.0) * scale
            elif bound == "non-negative":
                path[si] = p.number(key, default, min_value=0.0) * scale
            else:
                path[si] = p.number(key, default) * scale
    p.done()
    imu = t.table("imu")
    model = imu.string("model", imu_model, choices=("adis16488", "perfect"))
    rate = imu.number("rate_hz", imu_rate, above=0.0)
    imu.done()
    spec = UavSpec(
        id=aid,
        path=path,
        imu_model=model,
        imu_rate_hz=rate,
        aiding=t.mapping("aiding"),
        init_pos_std_m=t.number("init_pos_std_m", 0.05, above=0.0),
        init_vel_std_m_s=t.number("init_vel_std_m_s", 0.05, above=0.0),
        init_att_std_rad=_att_std(t),
        state_rate_hz=t.number("state_rate_hz", 10.0, above=0.0),
        size_m=t.vector("size_m", 3, (0.6, 0.6, 0.25)),
        takeoff_s=t.number("takeoff_s", 10.0, min_value=0.0),
    )
    t.done()
    return spec


def _att_std(t: Table) -> tuple[float, float, float]:
    """``init_att_std_deg``: one number for all axes, or [north, east, down] (down: heading)."""
    v = t.raw("init_att_std_deg", 2.0)
    vals = t.vector("init_att_std_deg", 3) if isinstance(v, list) else (
        t.number("init_att_std_deg", 2.0, above=0.0),) * 3
    if min(vals) <= 0.0:
        raise t.error("init_att_std_deg", "standard deviations must be > 0")
    return tuple(x * _DEG for x in vals)


def scenario_rng(sc: Scenario, seed: int, stream: str) -> np.random.Generator:
    """A deterministic random stream for one named consumer (agent id and purpose)."""
    key = [seed] + [ord(c) for c in f"{sc.name}/{stream}"]
    return np.random.default_rng(np.random.SeedSequence(key))
