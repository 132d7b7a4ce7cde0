"""The filter's state as data: the nominal-state record and the error-state layout.

The error state is a stack of named blocks; every size and index in the filter
comes from a `StateLayout`, so a later block (a per-source bias, say) is one
more entry here. The core blocks, in this order, come first in every layout::

    P_ID   dp_n   position error in n, m
    V_ID   dv_n   velocity error in n, m/s
    PHI_ID phi_n  attitude error, rad, resolved in n: C_nb = exp([phi x]) C^_nb
    BA_ID  dba_b  accelerometer bias error, m/s^2
    BG_ID  dbg_b  gyro bias error, rad/s

Errors are "true minus estimated". The nominal state they correct is
`NominalState` (defined beside the mechanisation in `swarm_relnav.ins`, which
advances it, and re-exported here).
"""

from __future__ import annotations

from collections.abc import Sequence

from ..errors import InputError
from ..ins import NominalState

__all__ = [
    "NominalState", "StateLayout", "CORE_LAYOUT", "BIAS_PREFIX", "bias_layout", "bias_slots",
    "P_ID", "V_ID", "PHI_ID", "BA_ID", "BG_ID", "N_STATES",
]


class StateLayout:
    """An ordered stack of named error-state blocks.

    Parameters
    ----------
    blocks : ``(name, size)`` pairs in state order; names unique, sizes >= 1.

    Attributes
    ----------
    names : block names in order; size : total dimension of the error state.
    """

    __slots__ = ("_blocks", "names", "size")

    def __init__(self, blocks: Sequence[tuple[str, int]]) -> None:
        slices: dict[str, slice] = {}
        start = 0
        for name, size in blocks:
            if not isinstance(name, str) or not name or name in slices:
                raise InputError(f"StateLayout: block names must be unique strings, got {name!r}")
            if isinstance(size, bool) or not isinstance(size, int) or size < 1:
                raise InputError(f"StateLayout: block {name!r} needs a size >= 1, got {size!r}")
            slices[name] = slice(start, start + size)
            start += size
        self._blocks = slices
        self.names = tuple(slices)
        self.size = start

    def __getitem__(self, name: str) -> slice:
        """The slice of block ``name`` in the error state (and in each axis of P)."""
        try:
            return self._blocks[name]
        except KeyError:
            raise InputError(f"StateLayout has no block {name!r} (has {self.names})") from None

    def __repr__(self) -> str:
        inner = ", ".join(f"({n!r}, {s.stop - s.start})" for n, s in self._blocks.items())
        return f"StateLayout([{inner}])"

    def extended(self, *blocks: tuple[str, int]) -> StateLayout:
        """This layout with ``blocks`` ``(name, size)`` appended after its own."""
        own = [(n, s.stop - s.start) for n, s in self._blocks.items()]
        return StateLayout(own + list(blocks))


#: The 15 core states of the INS error model, the start of every filter's layout.
CORE_LAYOUT = StateLayout([("p", 3), ("v", 3), ("phi", 3), ("ba", 3), ("bg", 3)])
P_ID = CORE_LAYOUT["p"]
V_ID = CORE_LAYOUT["v"]
PHI_ID = CORE_LAYOUT["phi"]
BA_ID = CORE_LAYOUT["ba"]
BG_ID = CORE_LAYOUT["bg"]
N_STATES = CORE_LAYOUT.size

#: Source-bias blocks are named ``bias0``, ``bias1``, ... (3 states each, m in n).
BIAS_PREFIX = "bias"


def bias_layout(n_sources: int, base: StateLayout = CORE_LAYOUT) -> StateLayout:
    """``base`` with ``n_sources`` source-bias blocks appended (``bias0`` ... ``bias<n-1>``)."""
    if isinstance(n_sources, bool) or not isinstance(n_sources, int) or n_sources < 0:
        raise InputError(f"n_sources must be an int >= 0, got {n_sources!r}")
    if n_sources == 0:
        return base
    return base.extended(*((f"{BIAS_PREFIX}{i}", 3) for i in range(n_sources)))


def bias_slots(layout: StateLayout) -> tuple[str, ...]:
    """The source-bias block names of ``layout``, in state order."""
    return tuple(n for n in layout.names
                 if n.startswith(BIAS_PREFIX) and n[len(BIAS_PREFIX):].isdigit())
