"""Leap-frog radio positioning: ranging model, role schedule, multilateration, faults.

See docs/radio.md. Modules, in import order:

- `faults`: scheduled radio faults (silent, stuck, biased; a member or ``"*"``).
- `ranging`: two-way ranging model (noise, bias, outliers, range, line of sight).
- `schedule`: leap-frog anchor/mover roles over time.
- `multilat`: position and covariance from ranges to anchors.
- `system`: the swarm's radio subsystem producing `RelativeFix` messages.
"""

from swarm_relnav.radio.faults import ALL_MEMBERS, FAULT_MODES, FaultEffect, RadioFault, RadioFaults
from swarm_relnav.radio.multilat import (
    NO_FIX_REASONS,
    SOLVERS,
    MultilatConfig,
    MultilatResult,
    gdop,
    multilaterate,
)
from swarm_relnav.radio.ranging import (
    OUTLIER_MODELS,
    OcclusionBox,
    RangingConfig,
    RangingModel,
    segments_blocked,
)
from swarm_relnav.radio.schedule import ANCHOR, MOVER, LeapfrogSchedule, Leg
from swarm_relnav.radio.system import RADIO_KIND, RadioSystem, anchor_set_id

__all__ = [
    "ALL_MEMBERS",
    "FAULT_MODES",
    "FaultEffect",
    "RadioFault",
    "RadioFaults",
    "NO_FIX_REASONS",
    "SOLVERS",
    "MultilatConfig",
    "MultilatResult",
    "gdop",
    "multilaterate",
    "OUTLIER_MODELS",
    "OcclusionBox",
    "RangingConfig",
    "RangingModel",
    "segments_blocked",
    "ANCHOR",
    "MOVER",
    "LeapfrogSchedule",
    "Leg",
    "RADIO_KIND",
    "RadioSystem",
    "anchor_set_id",
]
