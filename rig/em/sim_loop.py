"""The virtual EM flown directly on a TruthSim, in one Python loop: no bus, no link.

For quick rehearsals, Monte Carlo and the closed-loop tests; the node (rig/em/node.py) runs the same EmComputer
behind the bridge and the link. ``inject_missing`` plays the bridge's part of feeding the sensors the EM lacks
(design notes: "the bridge routes the simulated values for those channels to the EM through the link's
sensor-injection commands").
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bridge.attitude import converged_s
from rig.truth import TruthSim

from .computer import EmComputer
from .quat import angle_between


@dataclass(frozen=True)
class FlightLog:
    """One row per FSW cycle, truth sampled at the cycle's sensor read."""
    t: np.ndarray  # testbed time, s
    att_err_deg: np.ndarray  # smallest angle between estimate and truth (Fig. 5-6)
    rate_err_deg_s: np.ndarray  # |estimated - true| body rate (Fig. 5-7)
    angle_deg: np.ndarray  # true angle about SBF-Z (unwrapped)
    rate_deg_s: np.ndarray  # true rate about SBF-Z
    valid_sun: np.ndarray  # cycle had a valid Sun vector (a UKF measurement update)
    thr_cmd: np.ndarray  # (cycles, thrusters)

    def settled_after(self, ok: np.ndarray) -> float | None:
        """First time from which every later cycle satisfies ``ok`` (a mask over cycles); None if never."""
        return converged_s(self.t, ok)

    def converged_after(self, att_deg: float = 1.0, rate_deg_s: float = 0.05) -> float | None:
        """When the estimate settles within the attitude and rate error limits of the issue (1 deg, 0.05 deg/s)."""
        return self.settled_after((self.att_err_deg < att_deg) & (self.rate_err_deg_s < rate_deg_s))


def fly(truth: TruthSim, em: EmComputer, duration_s: float, inject_missing: bool = False) -> FlightLog:
    """Step the truth at its rate, run an FSW cycle whenever the EM's clock says so, command the thrusters."""
    rows = []
    t_end = truth.t + duration_s
    last = None
    while truth.t < t_end:
        due = em.next_cycle_t()
        tick = truth.step()
        for r in tick.readings:
            if inject_missing and r.kind != "mag" and r.face not in em.latch.fitted:
                em.latch.inject(r.kind, r.face, r.value, True)
            else:
                em.latch.hardware(r.kind, r.face, r.value, r.t)
        if tick.truth is not None:
            last = tick.truth
        if tick.t + 1e-9 < due or last is None:
            continue
        em.cycle()
        truth.command_thrusters(em.thr_cmd)
        f = em.fsw
        rows.append((tick.t, np.degrees(angle_between(f.att_quat, np.array(last.q))),
                     np.degrees(np.linalg.norm(f.body_rates - np.array(last.w))), np.degrees(last.angle_rad),
                     np.degrees(last.w[2]), f.valid_sunvec_meas, *f.thr_cmd))
    a = np.array(rows, dtype=float)
    return FlightLog(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4], a[:, 5].astype(bool), a[:, 6:])
