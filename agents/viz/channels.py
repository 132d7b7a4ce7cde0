"""Wire messages and simulator truth as Foxglove messages: one function per picture.

Pure: every function builds messages from its arguments and returns them; nothing is
logged here (`agents.viz.sink` does that). Recordings and the live view use the
same functions, so a file and a live session show the same channels.

Frames (the Foxglove ``frame_id`` strings). ``n`` is the navigation frame of DESIGN
(local-level NED at the swarm origin, m); ``enu`` is the same origin with ENU axes,
the parent of ``n`` by a fixed rotation, so a 3D panel with ``enu`` as its display
frame shows up as up. Each agent has a child frame of ``n`` named by its id (body
axes forward-right-down, at its estimated pose for a UAV, its published pose for a
rover); a rover's scanner is ``ID/scanner`` (scan plane x_s–y_s), a UAV's true pose
in the simulator ``ID/truth`` and its pure-INS position ``ID/ins``.

Times are swarm time: a message's ``timestamp`` is its ``t`` (s) as nanoseconds.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable, Mapping, Sequence

import numpy as np
from foxglove import messages as fm

from swarm_relnav.rotation import dcm_to_quat
from swarm_relnav.wire import Health, NavState, RelativeFix

__all__ = [
    "NAV_FRAME", "WORLD_FRAME", "C_ENU_NED", "FIX_STATUSES", "SERIES_SCHEMA",
    "FUSION_SCHEMA", "HEALTH_SCHEMA", "AIDING_SCHEMA", "scanner_frame", "timestamp",
    "ns_of", "world_transform", "frame_transform", "pose_in_frame", "path", "ellipsoid",
    "uav_entities", "static_scene", "rover_entities", "laser_scan", "fix_entity",
    "fusion_record", "series_record", "health_record", "aiding_record", "aiding_log",
    "kind_color", "state_transform", "N_SIGMA", "FIX_LIFETIME_S",
]

NAV_FRAME = "n"
WORLD_FRAME = "enu"
#: Takes n (NED) vectors to ENU: x_enu = east, y_enu = north, z_enu = up.
C_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: What became of a fix: seen on the bus (outcome unknown there), or a UAV's decision.
FIX_STATUSES = ("published", "fused", "rejected", "monitored", "dropped")
#: Ellipsoids are drawn at this many standard deviations.
N_SIGMA = 3.0
#: How long a fix stays in the 3D scene, s.
FIX_LIFETIME_S = 3.0

_KIND_RGB = {"laser": (1.0, 0.55, 0.0), "radio": (0.2, 0.5, 1.0)}
_PALETTE = ((0.6, 0.2, 0.8), (0.1, 0.7, 0.4), (0.9, 0.3, 0.6), (0.5, 0.5, 0.1),
            (0.2, 0.7, 0.8))
_STATUS_ALPHA = {"published": 0.25, "fused": 0.45, "rejected": 0.45, "monitored": 0.15,
                 "dropped": 0.1}
_REJECTED_RGB = (0.9, 0.1, 0.1)


def _num(kind: str) -> dict:
    return {"type": kind}


def _schema(title: str, props: Mapping[str, str]) -> dict:
    return {"title": title, "type": "object",
            "properties": {k: _num(v) for k, v in props.items()}}


#: JSON schemas of the structured channels (numbers: SI units named in the keys).
SERIES_SCHEMA = _schema("relnav.Series", {
    "t_s": "number", "std_n_m": "number", "std_e_m": "number", "std_d_m": "number",
    "std_3d_m": "number", "err_3d_m": "number", "err_h_m": "number", "err_d_m": "number",
    "nees_pos": "number"})
FUSION_SCHEMA = _schema("relnav.Fusion", {
    "t_s": "number", "uav": "string", "kind": "string", "src": "string", "seq": "integer",
    "status": "string", "reason": "string", "nis": "number", "test_ratio": "number",
    "reset": "boolean"})
HEALTH_SCHEMA = {"title": "relnav.Health", "type": "object", "properties": {
    "t_s": _num("number"), "src": _num("string"),
    "subsystems": {"type": "object", "additionalProperties": _num("string")}}}
AIDING_SCHEMA = _schema("relnav.Aiding", {"t_s": "number", "uav": "string", "mode": "string"})


def scanner_frame(ugv_id: str) -> str:
    """Frame id of a rover's scanner (scan plane x_s–y_s)."""
    return f"{ugv_id}/scanner"


def ns_of(t_s: float) -> int:
    """Swarm time in s as integer nanoseconds (a message's log time)."""
    return int(round(t_s * 1e9))


def timestamp(t_s: float) -> fm.Timestamp:
    """Swarm time in s as a Foxglove timestamp (t >= 0)."""
    sec, nsec = divmod(ns_of(t_s), 1_000_000_000)
    return fm.Timestamp(sec, nsec)


def _v3(v: Sequence[float]) -> fm.Vector3:
    return fm.Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _q(q_wxyz: Sequence[float]) -> fm.Quaternion:
    return fm.Quaternion(x=float(q_wxyz[1]), y=float(q_wxyz[2]), z=float(q_wxyz[3]),
                         w=float(q_wxyz[0]))


def _pose(p: Sequence[float], q_wxyz: Sequence[float] = (1.0, 0.0, 0.0, 0.0)) -> fm.Pose:
    return fm.Pose(position=_v3(p), orientation=_q(q_wxyz))


def kind_color(kind: str, alpha: float = 1.0) -> fm.Color:
    """A fixed colour per fix kind: laser orange, radio blue, others from a palette."""
    r, g, b = _KIND_RGB.get(kind) or _PALETTE[zlib.crc32(kind.encode()) % len(_PALETTE)]
    return fm.Color(r=r, g=g, b=b, a=alpha)


def world_transform(t_s: float) -> fm.FrameTransform:
    """``enu`` → ``n``: the fixed rotation `C_ENU_NED` (the origin is shared)."""
    return fm.FrameTransform(timestamp=timestamp(t_s), parent_frame_id=WORLD_FRAME,
                             child_frame_id=NAV_FRAME, translation=_v3((0.0, 0.0, 0.0)),
                             rotation=_q(dcm_to_quat(C_ENU_NED)))


def frame_transform(t_s: float, child: str, p_n: Sequence[float],
                    q_nb: Sequence[float], parent: str = NAV_FRAME) -> fm.FrameTransform:
    """``parent`` → ``child``: the child's origin ``p_n`` (m, in parent) and attitude
    ``q_nb`` ([w, x, y, z], child axes to parent)."""
    return fm.FrameTransform(timestamp=timestamp(t_s), parent_frame_id=parent,
                             child_frame_id=child, translation=_v3(p_n), rotation=_q(q_nb))


def pose_in_frame(t_s: float, p_n: Sequence[float],
                  q_nb: Sequence[float] = (1.0, 0.0, 0.0, 0.0)) -> fm.PoseInFrame:
    """A pose in ``n``: position (m) and body-to-n attitude ``[w, x, y, z]``."""
    return fm.PoseInFrame(timestamp=timestamp(t_s), frame_id=NAV_FRAME, pose=_pose(p_n, q_nb))


def path(t_s: float, points_n: Iterable[Sequence[float]]) -> fm.PosesInFrame:
    """A path in ``n`` from (k, 3) positions, m (orientation left at identity)."""
    return fm.PosesInFrame(timestamp=timestamp(t_s), frame_id=NAV_FRAME,
                           poses=[_pose(p) for p in points_n])


def ellipsoid(p_n: Sequence[float], cov_n: np.ndarray, color: fm.Color) -> fm.SpherePrimitive:
    """The `N_SIGMA` ellipsoid of a (3, 3) covariance (m², in n) about ``p_n`` (m).

    Axes are the covariance's eigenvectors, diameters ``2 N_SIGMA sqrt(λ)``.
    """
    lam, V = np.linalg.eigh(0.5 * (cov_n + np.transpose(cov_n)))
    if np.linalg.det(V) < 0.0:
        V[:, 2] = -V[:, 2]
    size = 2.0 * N_SIGMA * np.sqrt(np.clip(lam, 0.0, None))
    return fm.SpherePrimitive(pose=_pose(p_n, dcm_to_quat(V)), size=_v3(size), color=color)


def uav_entities(t_s: float, uav_id: str, p_n: Sequence[float], pos_std_m: Sequence[float],
                 size_m: Sequence[float]) -> list[fm.SceneEntity]:
    """A UAV's cuboid (``size_m`` forward, right, down, m, in its own frame) and its 3σ
    position ellipsoid in ``n`` from the one-sigma ``pos_std_m`` per n axis."""
    body = fm.SceneEntity(
        timestamp=timestamp(t_s), frame_id=uav_id, id=f"{uav_id}/body", frame_locked=True,
        cubes=[fm.CubePrimitive(pose=_pose((0.0, 0.0, 0.0)), size=_v3(size_m),
                                color=fm.Color(r=0.1, g=0.3, b=0.9, a=0.9))])
    sigma = fm.SceneEntity(
        timestamp=timestamp(t_s), frame_id=NAV_FRAME, id=f"{uav_id}/sigma",
        spheres=[ellipsoid(p_n, np.diag(np.square(np.asarray(pos_std_m, float))),
                           fm.Color(r=0.1, g=0.3, b=0.9, a=0.2))])
    return [body, sigma]


def static_scene(t_s: float, anchors_n: Mapping[str, Sequence[float]],
                 boxes: Iterable[tuple[Sequence[float], Sequence[float], float]]
                 ) -> fm.SceneUpdate:
    """Radio anchors (id → position in n, m) as spheres and clutter boxes
    ``(centre_n_m, size_m, yaw_rad)`` as cuboids, in ``n``."""
    anchors = [fm.SceneEntity(
        timestamp=timestamp(t_s), frame_id=NAV_FRAME, id=f"anchor/{aid}",
        spheres=[fm.SpherePrimitive(pose=_pose(p), size=_v3((0.4, 0.4, 0.4)),
                                    color=fm.Color(r=0.2, g=0.5, b=1.0, a=1.0))],
        texts=[fm.TextPrimitive(pose=_pose(np.asarray(p, float) + (0.0, 0.0, -0.5)),
                                billboard=True, font_size=12.0, scale_invariant=True,
                                color=fm.Color(r=1.0, g=1.0, b=1.0, a=1.0), text=aid)])
        for aid, p in anchors_n.items()]
    cubes = [fm.CubePrimitive(pose=_pose(c, (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))),
                              size=_v3(s), color=fm.Color(r=0.55, g=0.45, b=0.35, a=0.8))
             for c, s, yaw in boxes]
    clutter = fm.SceneEntity(timestamp=timestamp(t_s), frame_id=NAV_FRAME, id="clutter",
                             cubes=cubes)
    return fm.SceneUpdate(entities=[*anchors, clutter])


def rover_entities(t_s: float, ugv_id: str, range_max_m: float) -> list[fm.SceneEntity]:
    """A rover's scan plane (a disc of the scanner's range in x_s–y_s) and its turret (a
    short cylinder about z_s), both in ``ID/scanner`` and locked to it."""
    frame = scanner_frame(ugv_id)
    disc = fm.CylinderPrimitive(pose=_pose((0.0, 0.0, 0.0)),
                                size=_v3((2 * range_max_m, 2 * range_max_m, 0.01)),
                                bottom_scale=1.0, top_scale=1.0,
                                color=fm.Color(r=1.0, g=0.55, b=0.0, a=0.08))
    turret = fm.CylinderPrimitive(pose=_pose((0.0, 0.0, 0.0)), size=_v3((0.12, 0.12, 0.15)),
                                  bottom_scale=1.0, top_scale=1.0,
                                  color=fm.Color(r=0.3, g=0.3, b=0.3, a=1.0))
    return [fm.SceneEntity(timestamp=timestamp(t_s), frame_id=frame, id=f"{ugv_id}/scan_plane",
                           frame_locked=True, cylinders=[disc]),
            fm.SceneEntity(timestamp=timestamp(t_s), frame_id=frame, id=f"{ugv_id}/turret",
                           frame_locked=True, cylinders=[turret])]


def laser_scan(t_s: float, ugv_id: str, ranges_m: np.ndarray, theta1_rad: float,
               dtheta_rad: float) -> fm.LaserScan:
    """One sweep in ``ID/scanner``: ray r at ``theta1 + r dtheta`` (rad) from x_s towards
    y_s, range in m (NaN: no return)."""
    n = len(ranges_m)
    return fm.LaserScan(timestamp=timestamp(t_s), frame_id=scanner_frame(ugv_id),
                        pose=_pose((0.0, 0.0, 0.0)), start_angle=float(theta1_rad),
                        end_angle=float(theta1_rad + (n - 1) * dtheta_rad),
                        ranges=np.asarray(ranges_m, dtype=float).tolist())


def fix_entity(fix: RelativeFix, status: str) -> fm.SceneEntity:
    """A fix in ``n``: a point in its kind's colour and its 3σ ellipsoid, shaded by
    ``status`` (one of `FIX_STATUSES`; a rejected fix's ellipsoid is red). One entity per
    (kind, src, seq), so a UAV's decision replaces the published picture of the fix."""
    ell_rgb = _REJECTED_RGB if status == "rejected" else None
    alpha = _STATUS_ALPHA[status]
    ell_color = (fm.Color(r=ell_rgb[0], g=ell_rgb[1], b=ell_rgb[2], a=alpha)
                 if ell_rgb else kind_color(fix.kind, alpha))
    point = fm.SpherePrimitive(pose=_pose(fix.p_n), size=_v3((0.15, 0.15, 0.15)),
                               color=kind_color(fix.kind))
    sec, nsec = divmod(ns_of(FIX_LIFETIME_S), 1_000_000_000)
    return fm.SceneEntity(
        timestamp=timestamp(fix.t), frame_id=NAV_FRAME, id=f"fix/{fix.kind}/{fix.src}/{fix.seq}",
        lifetime=fm.Duration(sec, nsec),
        metadata=[fm.KeyValuePair(key="kind", value=fix.kind),
                  fm.KeyValuePair(key="src", value=fix.src),
                  fm.KeyValuePair(key="target", value=fix.target),
                  fm.KeyValuePair(key="status", value=status)],
        spheres=[point, ellipsoid(fix.p_n, fix.cov_n, ell_color)])


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def fusion_record(uav_id: str, fix: RelativeFix, status: str, reason: str,
                  nis: float, test_ratio: float, reset: bool) -> dict:
    """A UAV's decision on one fix (``nis``, ``test_ratio = nis / gate``: None when not
    computed)."""
    return {"t_s": fix.t, "uav": uav_id, "kind": fix.kind, "src": fix.src, "seq": fix.seq,
            "status": status, "reason": reason, "nis": _finite(nis),
            "test_ratio": _finite(test_ratio), "reset": bool(reset)}


def series_record(t_s: float, pos_std_m: Sequence[float], err_n_m: Sequence[float] | None = None,
                  nees_pos: float | None = None) -> dict:
    """Numbers for a Plot panel: one-sigma position per n axis and 3D (m); with the truth
    (simulator) the estimate's error ``err_n_m = p_est - p_true`` (m, n) as 3D, horizontal
    and down components, and the 3-dof position NEES."""
    s = np.asarray(pos_std_m, float)
    rec = {"t_s": t_s, "std_n_m": float(s[0]), "std_e_m": float(s[1]), "std_d_m": float(s[2]),
           "std_3d_m": float(np.linalg.norm(s))}
    if err_n_m is not None:
        e = np.asarray(err_n_m, float)
        rec.update(err_3d_m=float(np.linalg.norm(e)), err_h_m=float(np.hypot(e[0], e[1])),
                   err_d_m=float(e[2]))
    if nees_pos is not None:
        rec["nees_pos"] = _finite(nees_pos)
    return rec


def health_record(h: Health) -> dict:
    """A Health message as a record: sender, swarm time, subsystem → status."""
    return {"t_s": h.t, "src": h.src, "subsystems": dict(h.subsystems)}


def aiding_record(t_s: float, uav_id: str, mode: str) -> dict:
    """A UAV's aiding mode (a fix kind or ``none``) at ``t_s``."""
    return {"t_s": t_s, "uav": uav_id, "mode": mode}


def aiding_log(t_s: float, uav_id: str, old: str | None, new: str) -> fm.Log:
    """A Log line for the aiding log panel: the UAV's mode changed from ``old`` to ``new``."""
    text = f"{uav_id}: aiding {new}" if old is None else f"{uav_id}: aiding {old} -> {new}"
    return fm.Log(timestamp=timestamp(t_s), level=fm.LogLevel.Info, message=text,
                  name=uav_id)


def state_transform(state: NavState) -> fm.FrameTransform:
    """``n`` → the sender's frame at its published pose."""
    return frame_transform(state.t, state.src, state.p_n, state.q_nb)
