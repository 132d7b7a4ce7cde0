"""Compiled kernels: one decorator for the package's per-ray and per-scan loops.

The laser chain works on a thousand rays and a few boxes per scan, 40 scans a
second per rover. In NumPy each step is a short array operation whose call
overhead (about a microsecond) outweighs its arithmetic, and a scan passes
through a few hundred of them. Numba compiles the loops that carry this
work to machine code once; the compiled code is cached next to the module
(``cache=True``), so only the first run on a machine pays for compilation.

Numba invalidates a cached kernel only when its own source file changes, so a kernel
calls only kernels of its own module and reads no arrays of another. Maths that a
kernel shares with plain code has one implementation, the plain one in its own module;
the caller passes its result in (`swarm_relnav.fix` takes ``Rz(φs)`` from
`swarm_relnav.rotation.rot_z`). Inside kernels, matrix products are Numba's ``@``; a
cross-product matrix of a vector the kernel itself computes (``[rel_g ×]`` in
`swarm_relnav.fix`) is written out there, as it cannot be passed in.

``error_model="numpy"``: division follows IEEE 754 (x/0 is ±inf, 0/0 is NaN)
as NumPy does, instead of raising.
"""

from __future__ import annotations

from numba import njit as _njit

__all__ = ["kernel"]


def kernel(func):
    """Compile ``func`` with Numba in nopython mode, cached, IEEE division, GIL released."""
    return _njit(cache=True, nogil=True, error_model="numpy")(func)

