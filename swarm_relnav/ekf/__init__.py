"""Error-state EKF around the strapdown INS (loosely coupled), 15 core states.

Modules, imports running down the list:

- `state`: the nominal-state record `NominalState` and the error-state layout
  (`StateLayout`; the core blocks ``P_ID, V_ID, PHI_ID, BA_ID, BG_ID``, ``N_STATES``;
  the source-bias blocks of `bias_layout`);
- `model`: the continuous error model ``F``, its process noise and discretisation;
- `measurements`: typed measurement records and the `FusionResult` status record;
- `levelling`: the second-order levelling terms (derivation: docs/levelling.md;
  Groves section 5.6, Gelb 1974 ch. 6, Simon 2010);
- `history`: the delayed-fusion history and its replay;
- `filter`: `InsEkf` and `EkfConfig`.

Errors are "true minus estimated"; updates are Joseph-form and closed-loop
(`swarm_relnav.kalman`, Sola 2017 section 7.2 for the reset Jacobian).
"""

from .filter import EkfConfig, InsEkf
from .measurements import (
    BiasStart,
    FusionResult,
    PositionFix,
    PositionReset,
    ZeroRate,
    ZeroVelocity,
)
from .model import error_state_F
from .state import (
    BA_ID,
    BG_ID,
    CORE_LAYOUT,
    N_STATES,
    P_ID,
    PHI_ID,
    V_ID,
    NominalState,
    StateLayout,
    bias_layout,
    bias_slots,
)

__all__ = [
    "P_ID", "V_ID", "PHI_ID", "BA_ID", "BG_ID", "N_STATES", "CORE_LAYOUT", "StateLayout",
    "NominalState", "EkfConfig", "FusionResult", "InsEkf", "error_state_F",
    "PositionFix", "ZeroVelocity", "ZeroRate", "PositionReset", "BiasStart",
    "bias_layout", "bias_slots",
]
