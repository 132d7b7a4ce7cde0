"""Centre of a detected UAV from its hit points in the scan plane (paper §3).

``centroid`` (the paper): the mean of the hit points. Only the outline facing
the scanner is hit, so the mean sits on the near side of the true centre;
the paper reports 0.1–0.42 m.

``model`` (the paper's proposal, built here): the UAV's attitude from its own
NavState fixes the shape of the polygon the scan plane cuts from its cuboid;
that polygon is slid in the plane until the segment's rays, cast at it,
hit it at the ranges they measured (weighted least squares by Gauss-Newton,
see `model_centre`). The cut depends on where the box
centre lies across the plane (offset ``d`` along z_s); ``d`` comes from the
UAV's broadcast position, clipped into the box's reach. The out-of-plane
component of the fix is not observable from one plane: both methods report
the centre in the plane (z_s = 0) with a spread across it.

``centroid`` returns its covariance from per-ray range noise σ_r (radial),
ray-angle quantisation σ_θ = θ_δ/√12 (tangential) and a centre spread (the
estimator's own scatter, configured). ``model`` returns the fit's own: the
inverse of its information ``Jᵀ W J`` (with the hits' extent along the direction
the ranges pin least), one ray spacing ``r̄ σ_θ``, the configured spread, which
stands for the airframe's difference from the cuboid, and the shift of the fit
when the centre's offset across the plane moves by its σ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarm_relnav.errors import InputError
from swarm_relnav.jit import kernel

from .crosssection import box_cut

__all__ = ["CentreEstimate", "RETRY_CHI2", "centroid_centre", "model_centre", "support_half_m"]

#: Cost per ray (squared range residual over its variance) above which the model fit is
#: started again from other points (`_fit_cut`): about three σ on every ray.
RETRY_CHI2 = 9.0


@dataclass(frozen=True)
class CentreEstimate:
    """Centre ``x_s`` (3,) in s (m, z_s = 0), covariance ``cov_s`` (3, 3) m², method name."""

    x_s: np.ndarray
    cov_s: np.ndarray
    method: str


def support_half_m(C_sb: np.ndarray, half_m: np.ndarray) -> float:
    """Half-width (m) of the box across the scan plane: ``Σ_i |C_sb[2, i]| h_i``."""
    return float(np.abs(C_sb[2]) @ half_m)


@kernel
def _point_cov(ranges_m: np.ndarray, theta_rad: np.ndarray, sigma_r_m: np.ndarray,
               sigma_theta_rad: float) -> tuple[float, float, float]:
    """Σ over points of radial σ_r² u uᵀ + tangential (r σ_θ)² w wᵀ: its (xx, xy, yy) terms.

    ``u = (cos θ, sin θ)`` along the ray, ``w = (−sin θ, cos θ)`` across it.
    """
    xx = xy = yy = 0.0
    for i in range(ranges_m.size):
        c, s = math.cos(theta_rad[i]), math.sin(theta_rad[i])
        radial = sigma_r_m[i] ** 2
        tangential = (ranges_m[i] * sigma_theta_rad) ** 2
        xx += radial * c * c + tangential * s * s
        xy += (radial - tangential) * c * s
        yy += radial * s * s + tangential * c * c
    return xx, xy, yy


@kernel
def _mean_point(ranges_m: np.ndarray, theta_rad: np.ndarray) -> tuple[float, float]:
    """Mean (x_s, y_s) of the hit points (m)."""
    x = y = 0.0
    for i in range(ranges_m.size):
        x += ranges_m[i] * math.cos(theta_rad[i])
        y += ranges_m[i] * math.sin(theta_rad[i])
    return x / ranges_m.size, y / ranges_m.size


@kernel
def _normal_equations(ranges_m: np.ndarray, u0: np.ndarray, u1: np.ndarray,
                      sigma_r_m: np.ndarray, poly: np.ndarray, tx: float,
                      ty: float) -> tuple[int, float, float, float, float, float, float]:
    """The rays cast at ``poly`` shifted by ``(tx, ty)``: ``(m, cost, a11, a12, a22, g1, g2)``.

    ``m`` rays meet the polygon; ``cost`` is ``Σ (r_i − r̂_i)² / σ_i²`` over them plus
    one ``(r_i / σ_i)²`` for each ray that misses it (a hit where the placed polygon
    is not); ``A = Jᵀ W J`` and ``g = Jᵀ W (r − r̂)`` of the rays that meet it.
    """
    n_vert = poly.shape[0]
    a11 = a12 = a22 = g1 = g2 = cost = 0.0
    m = 0
    for i in range(ranges_m.size):
        best = math.inf
        jx = jy = 0.0
        for k in range(n_vert):
            ax, ay = poly[k, 0] + tx, poly[k, 1] + ty
            nxt = (k + 1) % n_vert
            ex, ey = poly[nxt, 0] - poly[k, 0], poly[nxt, 1] - poly[k, 1]
            den = u0[i] * ey - u1[i] * ex
            if den == 0.0:
                continue                                # ray parallel to the edge
            r_hat = (ax * ey - ay * ex) / den
            s_par = (ax * u1[i] - ay * u0[i]) / den
            if -1e-9 <= s_par <= 1.0 + 1e-9 and 0.0 < r_hat < best:
                best = r_hat
                jx, jy = ey / den, -ex / den
        w = 1.0 / (sigma_r_m[i] * sigma_r_m[i])
        if best < math.inf:
            m += 1
            res = ranges_m[i] - best
            cost += w * res * res
            a11 += w * jx * jx
            a12 += w * jx * jy
            a22 += w * jy * jy
            g1 += w * jx * res
            g2 += w * jy * res
        else:
            cost += w * ranges_m[i] * ranges_m[i]
    return m, cost, a11, a12, a22, g1, g2


@kernel
def _gauss_newton(ranges_m: np.ndarray, u0: np.ndarray, u1: np.ndarray,
                  sigma_r_m: np.ndarray, poly: np.ndarray, rounds: int, tx: float,
                  ty: float) -> tuple[bool, float, float, float, int, float, float, float]:
    """Gauss-Newton from ``(tx, ty)``: ``(ok, tx, ty, cost, m, a11, a12, a22)`` at the end,
    ``m`` the rays that meet the polygon there."""
    for _ in range(rounds):
        m, cost, a11, a12, a22, g1, g2 = _normal_equations(ranges_m, u0, u1, sigma_r_m,
                                                           poly, tx, ty)
        if m == 0:
            return False, tx, ty, math.inf, 0, 0.0, 0.0, 0.0
        # Solve the 2x2 normal equations in their eigenbasis; a direction whose
        # eigenvalue is under 1e-9 of the largest is not pinned and does not move.
        half_tr, half_diff = 0.5 * (a11 + a22), 0.5 * (a11 - a22)
        root = math.hypot(half_diff, a12)
        lam1, lam2 = half_tr + root, half_tr - root
        if lam1 <= 0.0:
            return False, tx, ty, math.inf, 0, 0.0, 0.0, 0.0
        ang = 0.5 * math.atan2(2.0 * a12, a11 - a22)
        c, s = math.cos(ang), math.sin(ang)
        q1 = c * g1 + s * g2
        q2 = -s * g1 + c * g2
        d1 = q1 / lam1
        d2 = q2 / lam2 if lam2 > 1e-9 * lam1 else 0.0
        dx, dy = c * d1 - s * d2, s * d1 + c * d2
        # Backtracking: a step that raises the cost (the rays cast at other faces there)
        # is halved until it does not, six times at most (a plain decrease test, not
        # Armijo's sufficient decrease, Nocedal and Wright §3.1).
        for _half in range(6):
            if _normal_equations(ranges_m, u0, u1, sigma_r_m, poly, tx + dx,
                                 ty + dy)[1] <= cost:
                break
            dx *= 0.5
            dy *= 0.5
        else:
            break
        tx += dx
        ty += dy
        if dx * dx + dy * dy < 1e-12:                       # settled to 1 µm
            break
    m, cost, a11, a12, a22, _g1, _g2 = _normal_equations(ranges_m, u0, u1, sigma_r_m, poly,
                                                         tx, ty)
    if m == 0:
        return False, tx, ty, math.inf, 0, 0.0, 0.0, 0.0
    return True, tx, ty, cost, m, a11, a12, a22


@kernel
def _fit_cut(ranges_m: np.ndarray, theta_rad: np.ndarray, sigma_r_m: np.ndarray,
             poly: np.ndarray, rounds: int,
             retry_chi2: float) -> tuple[bool, float, float, float, float, float]:
    """Place the cut polygon ``poly`` (V, 2) so the rays hit it where they hit the UAV.

    Ray i (direction ``u_i``) meets edge k (from vertex ``a_k`` along ``e_k``) of
    the polygon shifted by ``t`` at range ``r̂_i = ((a_k + t) × e_k) / (u_i × e_k)``
    with edge parameter ``s = ((a_k + t) × u_i) / (u_i × e_k)`` in [0, 1]; the
    nearest such hit is the predicted range. ``t`` minimises
    ``Σ_i (r_i − r̂_i(t))² / σ_i²`` over the rays that hit, by Gauss-Newton
    (Nocedal and Wright, *Numerical Optimization*, 2006, §10.3) with the Jacobian
    ``∂r̂_i/∂t = (e_y, −e_x) / (u_i × e_k)``: a ray grazing a face moves its
    predicted range by ``1 / sin`` of its incidence angle per metre of ``t``, so
    grazing rays pin the face's offset strongly and the face's direction not at all.
    A direction no ray pins (one face seen, its edges not) keeps the start, the
    hits' mean pushed back by half the polygon's mean radius.

    Which face a ray meets depends on ``t``, so the cost has stationary points where
    rays are cast at the wrong face (a few rays on a face's edge and the rest on
    the face next to it, the balance of their residuals zero). A fit that ends with
    every ray on the polygon and a cost above ``retry_chi2`` per ray is started again
    from the cheapest point of a grid around the first start, and the lower cost of
    the two fits wins.
    Returns ``(ok, t_x, t_y, a11, a12, a22)`` with ``Jᵀ W J`` at the end (the fit's
    information, m⁻²); not ok when no ray meets the polygon.
    """
    n, n_vert = ranges_m.size, poly.shape[0]
    u0, u1 = np.cos(theta_rad), np.sin(theta_rad)
    mx, my = _mean_point(ranges_m, theta_rad)
    radius = 0.0
    for k in range(n_vert):
        radius += math.hypot(poly[k, 0], poly[k, 1])
    radius /= n_vert
    grow = 1.0 + 0.5 * radius / math.hypot(mx, my)
    sx, sy = mx * grow, my * grow
    ok, tx, ty, cost, m, a11, a12, a22 = _gauss_newton(ranges_m, u0, u1, sigma_r_m, poly,
                                                       rounds, sx, sy)
    if ok and cost <= retry_chi2 * n:
        return True, tx, ty, a11, a12, a22
    if ok and m < n:
        # Some rays pass by the polygon's edge: a fit off by about a ray spacing at a
        # grazing corner, not one cast at the wrong face.
        return True, tx, ty, a11, a12, a22
    # A 13 x 13 grid of shifts, a sixth of the mean radius apart, within a radius of the
    # start: the cheapest point starts the fit again.
    best, bx, by = math.inf, sx, sy
    step = radius / 6.0
    for gx in range(-6, 7):
        for gy in range(-6, 7):
            px, py = sx + gx * step, sy + gy * step
            c = _normal_equations(ranges_m, u0, u1, sigma_r_m, poly, px, py)[1]
            if c < best:
                best, bx, by = c, px, py
    ok2, tx2, ty2, cost2, _m2, b11, b12, b22 = _gauss_newton(ranges_m, u0, u1, sigma_r_m,
                                                             poly, rounds, bx, by)
    if ok2 and cost2 < cost:
        ok, tx, ty, a11, a12, a22 = ok2, tx2, ty2, b11, b12, b22
    return ok, tx, ty, a11, a12, a22


@kernel
def _fit_covariance(ranges_m: np.ndarray, theta_rad: np.ndarray, poly: np.ndarray,
                    a11: float, a12: float, a22: float, sigma_theta_rad: float,
                    spread_m: float) -> tuple[float, float, float]:
    """In-plane covariance ``(c11, c12, c22)`` (m²) of a fit with information ``A``.

    The inverse of the fit's information ``A = Jᵀ W J`` (the weighted least squares
    estimate's asymptotic covariance, Seber and Wild, *Nonlinear Regression*, 1989, ch. 2)
    with the information of the hits' extent along ``u``, the direction ``A`` pins least,
    added as an independent measurement (information form, Simon 2006, §6.2): the hit
    points span ``s`` of the polygon's extent ``L`` along u; seen end to end, the centre
    is known to the ray spacing ``r̄ σ_θ`` at either end, seen in part it is anywhere in
    the part not seen, a uniform of width ``L − s``: ``σ_u² = (L − s)²/12 + 2 (r̄ σ_θ)²``
    (one spacing at either end, not the half of their sum a midpoint has: cautious on
    purpose, an end ray may graze a corner). On top: ``(r̄ σ_θ)²``, which places an edge
    only to a ray, and the method's own spread².
    """
    n = ranges_m.size
    r_mean = 0.0
    for i in range(n):
        r_mean += ranges_m[i]
    spacing2 = (r_mean / n * sigma_theta_rad) ** 2
    # u: the eigenvector of the smaller eigenvalue, across the major axis at
    # ang = atan2(2 a12, a11 - a22) / 2.
    ang = 0.5 * math.atan2(2.0 * a12, a11 - a22)
    ux, uy = -math.sin(ang), math.cos(ang)
    lo, hi = math.inf, -math.inf
    for i in range(n):
        x = ranges_m[i] * (ux * math.cos(theta_rad[i]) + uy * math.sin(theta_rad[i]))
        lo, hi = min(lo, x), max(hi, x)
    plo, phi = math.inf, -math.inf
    for k in range(poly.shape[0]):
        x = ux * poly[k, 0] + uy * poly[k, 1]
        plo, phi = min(plo, x), max(phi, x)
    unseen = max((phi - plo) - (hi - lo), 0.0)
    w = 1.0 / max(unseen * unseen / 12.0 + 2.0 * spacing2, 1e-12)
    b11, b12, b22 = a11 + w * ux * ux, a12 + w * ux * uy, a22 + w * uy * uy
    det = b11 * b22 - b12 * b12
    floor = spread_m * spread_m + spacing2
    if not det > 0.0:                                   # no information left: none claimed
        return 1e6, 0.0, 1e6
    return b22 / det + floor, -b12 / det, b11 / det + floor


def _embed(t: tuple[float, float], cov2: tuple[float, float, float], n: int, spread_m: float,
           across_m: float, method: str) -> CentreEstimate:
    """Centre in s and its covariance: the point terms ``cov2`` / n², the spread, across."""
    xx, xy, yy = (c / (n * n) for c in cov2)
    var = spread_m**2
    cov = np.array([[xx + var, xy, 0.0], [xy, yy + var, 0.0], [0.0, 0.0, across_m**2]])
    return CentreEstimate(np.array([t[0], t[1], 0.0]), cov, method)


def _hits(ranges_m, theta_rad, sigma_r_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The three per-hit arrays as float64, one length >= 1, or `InputError`."""
    r, th, sr = np.asarray(ranges_m, float), np.asarray(theta_rad, float), np.asarray(
        sigma_r_m, float)
    if r.ndim != 1 or r.size == 0 or th.shape != r.shape or sr.shape != r.shape:
        raise InputError(f"centre: ranges_m, theta_rad and sigma_r_m must be 1-D of one "
                         f"length >= 1, got {r.shape}, {th.shape}, {sr.shape}")
    return r, th, sr


def centroid_centre(ranges_m: np.ndarray, theta_rad: np.ndarray, sigma_r_m: np.ndarray,
                    sigma_theta_rad: float, spread_m: float,
                    across_m: float) -> CentreEstimate:
    """Mean of the hit points (paper §3).

    Parameters
    ----------
    ranges_m, theta_rad, sigma_r_m : ndarray, shape (n,)
        Range, ray angle and range σ of each hit.
    sigma_theta_rad : float
        Per-ray angle σ (quantisation).
    spread_m : float
        In-plane σ of the estimator's own offset from the true centre.
    across_m : float
        σ of the true centre across the plane (along z_s).
    """
    ranges_m, theta_rad, sigma_r_m = _hits(ranges_m, theta_rad, sigma_r_m)
    return _embed(_mean_point(ranges_m, theta_rad),
                  _point_cov(ranges_m, theta_rad, sigma_r_m, sigma_theta_rad), ranges_m.size,
                  spread_m, across_m, "centroid")


def model_centre(ranges_m: np.ndarray, theta_rad: np.ndarray, sigma_r_m: np.ndarray,
                 sigma_theta_rad: float, C_sb: np.ndarray, half_m: np.ndarray, d_m: float,
                 spread_m: float, across_m: float, rounds: int = 8,
                 d_std_m: float = 0.0) -> CentreEstimate | None:
    """Fit the known cuboid cut to the hits; None if the plane would miss the box.

    The cut polygon is placed at ``t`` and the segment's own rays are cast at
    it; ``t`` minimises the weighted squared differences between the measured
    and the predicted ranges (`_fit_cut`).

    Parameters
    ----------
    ranges_m, theta_rad, sigma_r_m : ndarray, shape (n,)
        Hits of one segment.
    sigma_theta_rad : float
        Per-ray angle σ (quantisation).
    C_sb : ndarray, shape (3, 3)
        UAV body-to-scanner rotation (from its attitude and the scanner pose).
    half_m : ndarray, shape (3,)
        Half edge lengths of the UAV cuboid (m).
    d_m : float
        Prior offset of the UAV centre along z_s (m); clipped to 90 % of the reach.
    spread_m : float
        In-plane σ of the airframe's difference from the cuboid (added to the fit's own).
    across_m : float
        As in `centroid_centre`.
    rounds : int
        Gauss-Newton rounds at most (a round whose step is under 1 µm is the last).
    d_std_m : float
        σ of the prior offset ``d_m`` (m, >= 0). The cut of a box turned or tilted
        against the plane changes with ``d``, and the fitted centre with it, not always
        linearly (a box at 45° to the plane: the same shift for ``d ± δ``). The fit is
        repeated at the two sigma points ``d ± d_std_m`` (``d`` the clipped ``d_m``; each
        point clipped into the reach too)
        and the mean of the outer products of their shifts from the fit at ``d`` is added
        to the covariance: the unscented transform's second moment (Julier and Uhlmann
        2004) with equal weights on the two points, taken about the nominal fit. A point
        that clips onto the nominal cut is left out and the other one counts whole.
    """
    ranges_m, theta_rad, sigma_r_m = _hits(ranges_m, theta_rad, sigma_r_m)
    reach = support_half_m(C_sb, half_m)
    d = min(max(float(d_m), -0.9 * reach), 0.9 * reach)
    poly = box_cut(C_sb, half_m, d)
    if poly is None:
        return None
    ok, tx, ty, a11, a12, a22 = _fit_cut(ranges_m, theta_rad, sigma_r_m, poly, rounds,
                                         RETRY_CHI2)
    if not ok:
        return None
    c11, c12, c22 = _fit_covariance(ranges_m, theta_rad, poly, a11, a12, a22,
                                    sigma_theta_rad, spread_m)
    if d_std_m > 0.0:
        # The sigma points about the offset of the nominal cut, each clipped into the
        # reach; a point that clips onto the nominal cut says nothing, and the other one
        # counts whole.
        shifts = []
        for dd in (d - d_std_m, d + d_std_m):
            dc = min(max(dd, -0.9 * reach), 0.9 * reach)
            cut = None if dc == d else box_cut(C_sb, half_m, dc)
            fit = None if cut is None else _fit_cut(ranges_m, theta_rad, sigma_r_m, cut,
                                                     rounds, RETRY_CHI2)
            if fit is not None and fit[0]:
                shifts.append((fit[1] - tx, fit[2] - ty))
        for sx, sy in shifts:
            c11 += sx * sx / len(shifts)
            c12 += sx * sy / len(shifts)
            c22 += sy * sy / len(shifts)
    cov = np.array([[c11, c12, 0.0], [c12, c22, 0.0], [0.0, 0.0, across_m**2]])
    return CentreEstimate(np.array([tx, ty, 0.0]), cov, "model")
