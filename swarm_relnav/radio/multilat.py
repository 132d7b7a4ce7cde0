"""Multilateration: a mover's position from ranges to k >= 4 anchors, with covariance.

Model (per anchor i, anchor position estimate a_i with covariance P_i, n frame):

    r_i = |x - a_i| + e_i,     e_i ~ N(0, sigma_r^2),

linearised about x with the unit line-of-sight vector u_i = (x - a_i) / |x - a_i|:

    dr_i = u_i^T dx - u_i^T da_i + e_i.

An anchor's own position error therefore enters only along its line of sight,
and the effective range variance is (Bahr and Leonard, "Minimizing trilateration
errors in the presence of uncertain landmark positions", ECMR 2007, who carry the
landmark covariance into the trilateration error in the same way)

    s_i^2 = sigma_r^2 + u_i^T P_i u_i.                                     (1)

With H the (k, 3) matrix of rows u_i^T and W = diag(1 / s_i^2) the weighted
least-squares fix has covariance

    cov(x) = (H^T W H)^-1,                                                  (2)

of which the part the anchors' errors contribute, the same for every fix of a leg
that uses these anchors (their survey or leg-start errors do not change while they
stand), is, with D = diag(u_i^T P_i u_i) and A = cov(x) H^T W the map from range errors
to the fix,

    cov_anchors(x) = A D A^T,                                               (2a)

and cov(x) - cov_anchors(x) = sigma_r^2 A A^T is the fix's own part (from (2),
A (W^-1) A^T = cov(x) and W^-1 = sigma_r^2 I + D).

The purely geometric dilution of precision is

    GDOP = sqrt(trace((H^T H)^-1))                                          (3)

(two-way ranging has no receiver clock unknown, so this GDOP is the position
DOP of the geometry alone). Anchor
errors are taken as independent between anchors; anchors that surveyed one
another in the previous leg are in truth correlated, which (2) ignores.

Solution: the closed form of the linearised problem (differences of squared
ranges against anchor 0, a linear system in x) gives the start of a weighted
Gauss-Newton iteration on the nonlinear problem. If Gauss-Newton has not
converged after ``gn_max_iter`` steps (or hits a singular normal matrix) the
problem goes to `scipy.optimize.least_squares` (Levenberg-Marquardt, MINPACK);
``solver = "least_squares"`` always uses it. The fast path exists for speed
only (docs/radio.md gives both figures); both minimise the same cost and agree
to the tolerance.
Anchors in one plane (e.g. rovers on flat ground) leave the linear system one
rank short: the start is then the in-plane solution lifted off the plane by
the mean range excess, on the side of ``p_prior_n`` (or upwards, -D, without a
prior).

No fix (`MultilatResult.reason`): ``"too_few_anchors"`` (fewer finite ranges
than ``min_anchors``), ``"gdop"`` (degenerate geometry or GDOP above
``gdop_max``), ``"not_converged"`` (the solver failed), ``"residual"`` (the sum
of squared normalised residuals, chi-square with k - 3 degrees of freedom when
the model holds, exceeds its ``1 - residual_alpha`` quantile).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import least_squares
from scipy.stats import chi2

from swarm_relnav.errors import InputError
from swarm_relnav.kalman import sym3_inverse
from swarm_relnav.radio.checks import check_choice, check_int, check_number

__all__ = ["NO_FIX_REASONS", "SOLVERS", "MultilatConfig", "MultilatResult", "multilaterate", "gdop"]

NO_FIX_REASONS = ("too_few_anchors", "gdop", "not_converged", "residual")
SOLVERS = ("gauss_newton", "least_squares")
#: Relative singular value below which anchors count as coplanar (or collinear).
_RANK_RTOL = 1e-6


@dataclass(frozen=True)
class MultilatConfig:
    """Acceptance limits of a radio fix.

    Attributes
    ----------
    min_anchors : fewest ranges that give a fix (>= 4: 3 unknowns plus one
        redundant range for the residual test).
    gdop_max : largest accepted GDOP, eq. (3), dimensionless.
    residual_alpha : false-alarm probability of the chi-square residual test.
    solver : ``"gauss_newton"`` (fast path, `least_squares` fallback) or
        ``"least_squares"`` (always `scipy.optimize.least_squares`).
    gn_max_iter : Gauss-Newton steps before falling back to `least_squares`.
    xtol_m : convergence threshold on the Gauss-Newton step, m.
    max_nfev : largest number of residual evaluations of `least_squares`.
    """

    min_anchors: int = 4
    gdop_max: float = 10.0
    residual_alpha: float = 1e-3
    solver: str = "gauss_newton"
    gn_max_iter: int = 10
    xtol_m: float = 1e-6
    max_nfev: int = 50

    def __post_init__(self) -> None:
        check_int(self, "min_anchors", lo=4)
        check_number(self, "gdop_max", lo=0.0, lo_open=True)
        check_number(self, "residual_alpha", lo=0.0, hi=1.0, lo_open=True)
        check_choice(self, "solver", SOLVERS)
        check_int(self, "gn_max_iter", lo=1)
        check_number(self, "xtol_m", lo=0.0, lo_open=True)
        check_int(self, "max_nfev", lo=2)


_DEFAULT_CONFIG = MultilatConfig()


@dataclass(frozen=True, eq=False)
class MultilatResult:
    """Outcome of one multilateration.

    Attributes
    ----------
    ok : True if a fix was accepted.
    reason : None when ok, otherwise one of NO_FIX_REASONS.
    p_n : (3,) fix in n, m (the last iterate when not ok; NaN if there was none).
    cov_n : (3, 3) covariance of p_n, m^2, eq. (2) (NaN when not computed).
    gdop : eq. (3) at p_n (inf for degenerate geometry, NaN if not reached).
    chi2 : sum of squared normalised residuals (NaN if not reached).
    dof : degrees of freedom of chi2, k - 3.
    n_used : number of ranges used, k.
    used : (K,) bool, which of the input ranges were used.
    quality : 0..1, (1 - gdop/gdop_max) * (1 - chi2/chi2_limit), 0 when not ok.
    anchor_cov_n : (3, 3) the anchors' part of cov_n, m^2, eq. (2a) (zero for exact
        anchors; None when not ok).
    """

    ok: bool
    reason: str | None
    p_n: np.ndarray
    cov_n: np.ndarray
    gdop: float
    chi2: float
    dof: int
    n_used: int
    used: np.ndarray
    quality: float
    anchor_cov_n: np.ndarray | None = None


@lru_cache(maxsize=256)
def _chi2_limit(dof: int, alpha: float) -> float:
    return float(chi2.isf(alpha, dof))


def _inv3_sym(N: tuple[float, ...]) -> tuple[float, ...] | None:
    """Inverse (upper triangle) of a symmetric normal matrix; None if rank-deficient."""
    return sym3_inverse(*N, _RANK_RTOL)


def _sym3(m: tuple[float, float, float, float, float, float]) -> np.ndarray:
    m00, m01, m02, m11, m12, m22 = m
    return np.array([[m00, m01, m02], [m01, m11, m12], [m02, m12, m22]])


def _normal_equations(rows: list) -> tuple[tuple[float, ...], tuple[float, float, float]]:
    """Normal equations of a linear least-squares problem in x (3,), row by row.

    ``rows`` holds ``(j_x, j_y, j_z, e)`` per measurement: a row of the (k, 3)
    Jacobian J and its residual e (weights already applied to both). Returns the
    upper triangle ``(n00, n01, n02, n11, n12, n22)`` of ``N = J^T J`` and
    ``g = J^T e`` (3,): the step is ``N^-1 g``. Plain floats: at k <= 10 numpy's
    per-call overhead costs several times the arithmetic.
    """
    n00 = n01 = n02 = n11 = n12 = n22 = g0 = g1 = g2 = 0.0
    for jx, jy, jz, ei in rows:
        n00 += jx * jx
        n01 += jx * jy
        n02 += jx * jz
        n11 += jy * jy
        n12 += jy * jz
        n22 += jz * jz
        g0 += jx * ei
        g1 += jy * ei
        g2 += jz * ei
    return (n00, n01, n02, n11, n12, n22), (g0, g1, g2)


def _solve(N: tuple[float, ...],
           g: tuple[float, float, float]) -> tuple[float, float, float] | None:
    """``N^-1 g`` for the upper triangle N of a symmetric 3x3 matrix; None if rank-deficient."""
    inv = _inv3_sym(N)
    if inv is None:
        return None
    i00, i01, i02, i11, i12, i22 = inv
    g0, g1, g2 = g
    return (i00 * g0 + i01 * g1 + i02 * g2, i01 * g0 + i11 * g1 + i12 * g2,
            i02 * g0 + i12 * g1 + i22 * g2)


def _gdop(HtH: tuple[float, ...]) -> float:
    """Eq. (3) from the upper triangle of H^T H; inf if it is singular."""
    G_inv = _inv3_sym(HtH)
    if G_inv is None:
        return math.inf
    return math.sqrt(G_inv[0] + G_inv[3] + G_inv[5])


def gdop(H: np.ndarray) -> float:
    """GDOP, eq. (3), of the unit line-of-sight rows H (k, 3); inf if H^T H is singular."""
    return _gdop(_normal_equations([(*h, 0.0) for h in np.asarray(H, dtype=float).tolist()])[0])


def _initial_guess(a_n: np.ndarray, r_m: np.ndarray, p_prior_n: np.ndarray | None):
    """Closed-form start from differenced squared ranges; None if the anchors are collinear.

    |x - a_i|^2 - |x - a_0|^2 = r_i^2 - r_0^2 is linear in x:
    2 (a_i - a_0)^T x = |a_i|^2 - |a_0|^2 - r_i^2 + r_0^2, solved in the least-squares
    sense about the anchors' centroid (for conditioning).
    """
    c_n = a_n.sum(axis=0) / a_n.shape[0]
    a = a_n - c_n
    sq = (a * a).sum(axis=1)
    b = (sq[1:] - sq[0] - r_m[1:] ** 2 + r_m[0] ** 2).tolist()
    A = 2.0 * (a[1:] - a[0])
    x = _solve(*_normal_equations([(*j, bi) for j, bi in zip(A.tolist(), b, strict=True)]))
    if x is not None:
        return np.array(x) + c_n
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    if s[1] <= _RANK_RTOL * s[0]:
        return None
    # Coplanar anchors: minimum-norm (in-plane) solution, lifted along the plane
    # normal v by the mean excess of the squared ranges.
    x = Vt[:2].T @ ((U[:, :2].T @ np.array(b)) / s[:2])
    v = Vt[2]
    lift2 = float(np.mean(r_m**2 - ((x - a) ** 2).sum(axis=1)))
    h = math.sqrt(max(lift2, 0.0))
    if p_prior_n is not None:
        side = 1.0 if float(v @ (p_prior_n - c_n)) >= 0.0 else -1.0
    else:
        side = -1.0 if v[2] > 0.0 else 1.0
    return x + side * h * v + c_n


def _gauss_newton(rows: list, x: np.ndarray, max_iter: int,
                  xtol_m: float) -> tuple[np.ndarray, bool]:
    """Weighted Gauss-Newton on f_i(x) = w_i (|x - a_i| - r_i); returns (x, converged).

    ``rows`` holds ``((a_x, a_y, a_z), r_i, w_i)`` per anchor.
    """
    x0, x1, x2 = x.tolist()
    tol2 = xtol_m * xtol_m
    for _ in range(max_iter):
        J = []
        for (ax, ay, az), ri, wi in rows:
            dx, dy, dz = x0 - ax, x1 - ay, x2 - az
            rho = math.sqrt(dx * dx + dy * dy + dz * dz)
            if rho == 0.0:
                return np.array([x0, x1, x2]), False
            s = wi / rho
            J.append((dx * s, dy * s, dz * s, (ri - rho) * wi))
        step = _solve(*_normal_equations(J))
        if step is None:
            return np.array([x0, x1, x2]), False
        s0, s1, s2 = step
        x0, x1, x2 = x0 + s0, x1 + s1, x2 + s2
        step2 = s0 * s0 + s1 * s1 + s2 * s2
        if not math.isfinite(step2):
            return np.array([x0, x1, x2]), False
        if step2 <= tol2:
            return np.array([x0, x1, x2]), True
    return np.array([x0, x1, x2]), False


def _effective_vars(a: list, P: list | None, var0: float, x: np.ndarray) -> list[float] | None:
    """Eq. (1) for each anchor at x; None if x sits on an anchor."""
    x0, x1, x2 = x.tolist()
    out = []
    for i, (ax, ay, az) in enumerate(a):
        dx, dy, dz = x0 - ax, x1 - ay, x2 - az
        rho2 = dx * dx + dy * dy + dz * dz
        if rho2 == 0.0:
            return None
        if P is None:
            out.append(var0)
            continue
        p00, p01, p02, p10, p11, p12, p20, p21, p22 = P[i]
        q = (dx * (p00 * dx + p01 * dy + p02 * dz) + dy * (p10 * dx + p11 * dy + p12 * dz)
             + dz * (p20 * dx + p21 * dy + p22 * dz))
        out.append(var0 + q / rho2)
    return out


def _geometry(a: list, r: list, var: list, x: np.ndarray):
    """H^T H, H^T W H (upper triangles) and the chi-square sum at x."""
    x0, x1, x2 = x.tolist()
    H, HW = [], []
    c2 = 0.0
    for (ax, ay, az), ri, vi in zip(a, r, var, strict=True):
        dx, dy, dz = x0 - ax, x1 - ay, x2 - az
        rho = math.sqrt(dx * dx + dy * dy + dz * dz)
        ux, uy, uz = dx / rho, dy / rho, dz / rho
        sw = 1.0 / math.sqrt(vi)
        H.append((ux, uy, uz, 0.0))
        HW.append((ux * sw, uy * sw, uz * sw, 0.0))
        c2 += (rho - ri) * (rho - ri) * (1.0 / vi)
    return _normal_equations(H)[0], _normal_equations(HW)[0], c2


def multilaterate(p_anchors_n: np.ndarray, ranges_m: np.ndarray, sigma_range_m: float,
                  cov_anchors_n: np.ndarray | None = None, config: MultilatConfig | None = None,
                  p_prior_n: np.ndarray | None = None) -> MultilatResult:
    """Position and covariance of a mover from ranges to anchors.

    Parameters
    ----------
    p_anchors_n : (K, 3) anchor position estimates in n, m.
    ranges_m : (K,) measured ranges, m; NaN entries are skipped.
    sigma_range_m : one-sigma range noise assumed by the solver, m (> 0).
    cov_anchors_n : (K, 3, 3) anchor position covariances, m^2; None = exact anchors.
    config : acceptance limits; default `MultilatConfig()`.
    p_prior_n : (3,) rough mover position in n, m, used only to pick the side of
        a plane of coplanar anchors.

    Returns
    -------
    MultilatResult (equations (1)-(3) of the module docstring).
    """
    cfg = config if config is not None else _DEFAULT_CONFIG
    a_all = np.asarray(p_anchors_n, dtype=float)
    r_all = np.asarray(ranges_m, dtype=float)
    K = r_all.shape[0] if r_all.ndim == 1 else -1
    if a_all.shape != (K, 3):
        raise InputError(f"multilaterate: p_anchors_n must be (K, 3) with K = len(ranges_m), "
                         f"got {a_all.shape} and {r_all.shape}")
    if not (sigma_range_m > 0.0 and math.isfinite(sigma_range_m)):
        raise InputError(
            f"multilaterate: sigma_range_m must be finite and > 0, got {sigma_range_m}")
    if cov_anchors_n is not None:
        P_all = np.asarray(cov_anchors_n, dtype=float)
        if P_all.shape != (K, 3, 3):
            raise InputError(f"multilaterate: cov_anchors_n must be ({K}, 3, 3), got {P_all.shape}")
    used = np.isfinite(r_all) & np.isfinite(a_all).all(axis=1)
    k = int(np.count_nonzero(used))

    def no_fix(reason, x=None, cov=None, g=math.nan, c2=math.nan):
        return MultilatResult(False, reason, np.full(3, np.nan) if x is None else x,
                              np.full((3, 3), np.nan) if cov is None else cov,
                              g, c2, k - 3, k, used, 0.0)

    if k < cfg.min_anchors:
        return no_fix("too_few_anchors")
    all_used = k == K
    a_np, r_np = (a_all, r_all) if all_used else (a_all[used], r_all[used])
    a, r = a_np.tolist(), r_np.tolist()
    P = None if cov_anchors_n is None else \
        (P_all if all_used else P_all[used]).reshape(k, 9).tolist()
    var0 = sigma_range_m * sigma_range_m

    x0 = _initial_guess(a_np, r_np, None if p_prior_n is None else np.asarray(p_prior_n, float))
    if x0 is None or not math.isfinite(float(x0.sum())):
        return no_fix("gdop", g=math.inf)
    var_start = _effective_vars(a, P, var0, x0)
    if var_start is None:
        # A start exactly on an anchor has no line of sight to it: step off by 1 mm.
        x0 = x0 + 1e-3
        var_start = _effective_vars(a, P, var0, x0)
    # Weights from the lines of sight at the start; eq. (2) is re-evaluated at the fix.
    w = [1.0 / math.sqrt(v) for v in var_start]
    x, converged = x0, False
    if cfg.solver == "gauss_newton":
        x, converged = _gauss_newton(list(zip(a, r, w, strict=True)), x0, cfg.gn_max_iter,
                                     cfg.xtol_m)
    if not converged:
        w_np = np.array(w)

        def fun(x):
            d = x - a_np
            return (np.sqrt((d * d).sum(axis=1)) - r_np) * w_np

        def jac(x):
            d = x - a_np
            return d * (w_np / np.sqrt((d * d).sum(axis=1)))[:, None]

        sol = least_squares(fun, x0, jac=jac, method="lm", max_nfev=cfg.max_nfev,
                            xtol=1e-12, ftol=1e-12, gtol=1e-12)
        x = sol.x
        if sol.status <= 0 or not math.isfinite(float(x.sum())):
            return no_fix("not_converged", x=x)
    var = _effective_vars(a, P, var0, x)
    if var is None:
        return no_fix("gdop", x=x, g=math.inf)
    HtH, HtWH, c2 = _geometry(a, r, var, x)
    g = _gdop(HtH)
    if not g <= cfg.gdop_max:
        return no_fix("gdop", x=x, g=g)
    cov_t = _inv3_sym(HtWH)                                                          # eq. (2)
    if cov_t is None:
        return no_fix("gdop", x=x, g=math.inf)
    cov = _sym3(cov_t)
    dof = k - 3
    limit = _chi2_limit(dof, cfg.residual_alpha)
    if c2 > limit:
        return no_fix("residual", x=x, cov=cov, g=g, c2=c2)
    quality = (1.0 - g / cfg.gdop_max) * (1.0 - c2 / limit)
    return MultilatResult(True, None, x, cov, g, c2, dof, k, used, float(quality),
                          _anchor_part(a_np, x, var, var0, cov))


def _anchor_part(a_n: np.ndarray, x: np.ndarray, var: list, var0: float,
                 cov: np.ndarray) -> np.ndarray:
    """Eq. (2a): ``A D A^T`` with ``A = cov H^T W``, (3, 3) m^2."""
    d = x - a_n
    U = d / np.sqrt((d * d).sum(axis=1))[:, None]
    v = np.array(var)
    A = cov @ (U / v[:, None]).T
    out = (A * (v - var0)) @ A.T
    return 0.5 * (out + out.T)
