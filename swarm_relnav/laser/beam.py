"""Beam model of a range finder (Thrun, Burgard & Fox, Probabilistic Robotics, §6.3).

A reading is drawn from a mixture of four components, chosen with
probabilities ``z_hit + z_short + z_max + z_rand = 1``:

hit
    Gaussian around the true range ``r*`` with range-dependent σ (Eq. 6.4).
short
    Exponential on ``[0, r*]`` with rate ``λ_short`` (Eq. 6.7): unmodelled
    objects in front of the target.
max
    A failure: the sensor reports no return (Eq. 6.9).
rand
    Uniform on ``[0, z_max]`` (Eq. 6.10), z_max = the geometry's range_max_m.

A ray whose true range is "no object" (NaN) has no hit or short reading; its
hit, short and max components all give no return, the random one a uniform
reading. The default σ follows the UTM-30LX-EW accuracy specification
(Hokuyo UTM-30LX-EW specification sheet: ±30 mm for 0.1–10 m, ±50 mm for
10–30 m), taken as one standard deviation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarm_relnav.errors import InputError
from swarm_relnav.jit import kernel

__all__ = ["BeamModel", "HIT", "SHORT", "MAX", "RAND"]

HIT, SHORT, MAX, RAND = 0, 1, 2, 3
"""Component codes returned by `BeamModel.sample_components`."""


@kernel
def _draw(true_m: np.ndarray, uniform: np.ndarray, noise: np.ndarray, cum_hit: float,
          cum_short: float, cum_max: float, sigma_near_m: float, sigma_far_m: float,
          sigma_switch_m: float, lambda_short_per_m: float,
          range_max_m: float) -> tuple[np.ndarray, np.ndarray]:
    """One reading per ray from uniforms ``uniform`` (2, R) and standard normals ``noise`` (R,).

    ``uniform[0]`` picks the component; ``uniform[1]`` places a short or random reading.
    """
    out = np.empty(true_m.size)
    comp = np.empty(true_m.size, dtype=np.int8)
    for i in range(true_m.size):
        r, u = true_m[i], uniform[0, i]
        if u < cum_hit:
            comp[i] = HIT
            out[i] = r + (sigma_near_m if r <= sigma_switch_m else sigma_far_m) * noise[i]
        elif u < cum_short:
            # Inverse CDF of the exponential truncated to [0, r*] (Thrun Eq. 6.7).
            comp[i] = SHORT
            tail = 1.0 - math.exp(-lambda_short_per_m * r)
            out[i] = -math.log1p(-uniform[1, i] * tail) / lambda_short_per_m
        elif u < cum_max:
            comp[i] = MAX
            out[i] = math.nan
        else:
            comp[i] = RAND
            out[i] = uniform[1, i] * range_max_m
    return out, comp


@dataclass(frozen=True)
class BeamModel:
    """Mixture weights and parameters of the beam model.

    Parameters
    ----------
    z_hit, z_short, z_max, z_rand : float
        Component probabilities, each >= 0, summing to 1.
    lambda_short_per_m : float
        Rate of the short-reading exponential (1/m), > 0.
    sigma_near_m, sigma_far_m : float
        Hit σ (m) up to and beyond ``sigma_switch_m``.
    sigma_switch_m : float
        Range (m) at which σ changes from near to far.
    """

    z_hit: float = 0.97
    z_short: float = 0.01
    z_max: float = 0.01
    z_rand: float = 0.01
    lambda_short_per_m: float = 0.5
    sigma_near_m: float = 0.03
    sigma_far_m: float = 0.05
    sigma_switch_m: float = 10.0

    def __post_init__(self) -> None:
        weights = (self.z_hit, self.z_short, self.z_max, self.z_rand)
        for name in ("z_hit", "z_short", "z_max", "z_rand", "lambda_short_per_m",
                     "sigma_near_m", "sigma_far_m", "sigma_switch_m"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0.0:
                raise InputError(f"BeamModel.{name} must be finite and >= 0, got {value!r}")
        if abs(sum(weights) - 1.0) > 1e-9:
            raise InputError(f"BeamModel weights z_hit+z_short+z_max+z_rand must sum to 1, "
                             f"got {sum(weights)!r}")
        if self.lambda_short_per_m <= 0.0:
            raise InputError("BeamModel.lambda_short_per_m must be > 0")

    def sigma_m(self, range_m: np.ndarray) -> np.ndarray:
        """Hit standard deviation (m) at ``range_m`` (same shape)."""
        return np.where(np.asarray(range_m) <= self.sigma_switch_m,
                        self.sigma_near_m, self.sigma_far_m)

    def sample_components(self, true_m: np.ndarray, range_max_m: float,
                          rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Draw one reading per ray.

        Parameters
        ----------
        true_m : ndarray, shape (R,)
            True range per ray (m), NaN = nothing to hit.
        range_max_m : float
            z_max of the random component (m).
        rng : numpy.random.Generator
            Source of randomness (seed it for reproducible scans).

        Returns
        -------
        readings_m : ndarray, shape (R,)
            Drawn range (m), NaN = no return. Not yet limited to the sensor's
            range window.
        component : ndarray of int8, shape (R,)
            HIT, SHORT, MAX or RAND per ray.
        """
        true_m = np.asarray(true_m, dtype=float)
        u = rng.random((2, true_m.size))
        noise = rng.standard_normal(true_m.size)
        return _draw(true_m, u, noise, self.z_hit, self.z_hit + self.z_short,
                     self.z_hit + self.z_short + self.z_max, self.sigma_near_m,
                     self.sigma_far_m, self.sigma_switch_m, self.lambda_short_per_m,
                     float(range_max_m))

    def sample(self, true_m: np.ndarray, range_max_m: float,
               rng: np.random.Generator) -> np.ndarray:
        """Readings only (m), shape (R,); see `sample_components`."""
        return self.sample_components(true_m, range_max_m, rng)[0]
