"""The beacon: a radio anchor; one beacon per swarm also hosts the radio subsystem.

Every beacon publishes its surveyed position as a NavState (role "beacon").
The host beacon runs `swarm_relnav.radio.RadioSystem`: the ranging rounds of
the movers to the current leg's anchors (simulated from the truth) and
their multilateration, with each anchor's position taken from that anchor's
own NavState, and publishes the radio fixes on
``relnav/SWARM/fix/radio/ANCHOR_SET/TARGET``. It holds a liveliness token
``relnav/SWARM/alive/radio/ANCHOR_SET`` for every anchor set of the schedule
(all known before the first step), for as long as it runs.
"""

from __future__ import annotations

import numpy as np

from swarm_relnav.bus import UNNUMBERED, RelnavBus, state_subscription_key
from swarm_relnav.radio import (
    RADIO_KIND,
    RadioFaults,
    RadioSystem,
    RangingModel,
)
from swarm_relnav.wire import NavState

from .base import Agent
from .scenario import BeaconSpec, Scenario, scenario_rng
from .world import World

__all__ = ["BeaconAgent"]


class BeaconAgent(Agent):
    role = "beacon"

    def __init__(self, spec: BeaconSpec, sc: Scenario, world: World, bus: RelnavBus,
                 seed: int) -> None:
        super().__init__(spec.id, bus)
        self.spec = spec
        self.world = world
        rng = scenario_rng(sc, seed, f"{spec.id}/survey")
        self.p_est_n = np.array(spec.position_n_m) + rng.normal(0.0, spec.pos_std_m, 3)
        self._state_next_t = 0.0
        self.radio: RadioSystem | None = None
        if sc.radio.enabled and sc.radio.host == spec.id:
            faults = RadioFaults(sc.radio.faults)
            ranging = RangingModel(sc.radio.ranging, scenario_rng(sc, seed, "radio/ranging"),
                                   faults=faults)
            self.radio = RadioSystem(sc.radio.schedule.build(), ranging, sc.radio.multilat)
            # A token per anchor set its fixes are sent under: the UAVs' radio source
            # requires one (`SourceConfig.require_alive`), so an id nobody announced is
            # dropped, and the host's departure takes the radio away at once.
            for sender in self.radio.sender_ids():
                self.declare_alive(RADIO_KIND, sender)
            self.states = self.inbox(state_subscription_key(bus.swarm), expected=NavState)
            self.estimates: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.fixes_published = 0

    def step(self, t_end_s: float) -> None:
        if t_end_s + 1e-9 >= self._state_next_t:
            self._state_next_t += 0.1
            self.publish(NavState(self.id, UNNUMBERED, t_end_s, "beacon",
                                  self.p_est_n, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]),
                                  np.full(3, self.spec.pos_std_m), "none"))
        if self.radio is not None:
            for r in self.received(self.states):
                m = r.msg
                self.estimates[m.src] = (m.p_n, np.diag(np.square(m.pos_std_m)))
            self.estimates[self.id] = (self.p_est_n, np.eye(3) * self.spec.pos_std_m**2)
            for fx in self.radio.step(t_end_s, self.world.member_p_n(t_end_s), self.estimates):
                self.publish(fx)
                self.fixes_published += 1
                self.world.note_shared_error(RADIO_KIND, fx.src, fx.target,
                                             self.radio.shared_error_n[fx.target][1])
        self.publish_health(t_end_s)

    def health(self) -> dict[str, str]:
        h = {"radio_anchor": "ok"}
        if self.radio is not None:
            failed = self.radio.ranging.faults is not None and \
                self.radio.ranging.faults.subsystem_failed(self._state_next_t)
            h["radio"] = "failed" if failed else "ok"
        return h
