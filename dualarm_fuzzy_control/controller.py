"""PI+PD fuzzy joint controller of the paper (Fig. 4, Eqs. 15-22) and the PD-only controller.

One :class:`FuzzyJointController` per joint, with its own state (the PI part's accumulated torque).
Per sample k, with e = q_ref - q (rad) and de = dq_ref - dq (rad/s):

    PD part (Eqs. 17-19):  u_PD(k) = SFu  F(SF1 e, SF2 de)
    PI part (Eqs. 20-22):  Delta u_PI(k) = SFdu F(SF3 e, SF4 de)
                   (Eq. 15) u_PI(k) = u_PI(k-1) + Delta u_PI(k),  u_PI(-1) = 0
    PI+PD   (Eq. 16):      u(k) = u_PD(k) + u_PI(k) + u_ff(k)

F is the Mamdani system of :mod:`.fuzzy` (inputs clipped to [-1, 1], so |u_PD| <= SFu and
|Delta u_PI| <= SFdu per sample). ``controller_type = "pd"`` is the paper's conventional
controller: the PD part alone (u_PI = 0). ``u_ff`` is an optional additive feed-forward torque
(e.g. the grip force). Because the PI part accumulates once per sample, its integral gain is
SFdu/dt: the same SFdu with a different dt is a different controller.

Effort limit (``effort_limit_N_m`` = L > 0, as a URDF joint's ``<limit effort=...>``; 0 = none):
the command is saturated, u(k) = clip(u_PD + u_PI + u_ff, -L, L), and the PI part integrates
conditionally (anti-windup): an increment that would drive the output further into saturation is
not accumulated, u_PI(k) = u_PI(k-1). Within the limit nothing changes, bit for bit.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .params import ControllerParams


class ControlOutput(NamedTuple):
    """Torques of one sample (N m): total u = u_pd + u_pi + u_ff and its parts; with an effort
    limit, u is that sum saturated to +-limit (see :attr:`FuzzyJointController.saturated`)."""

    u: float
    u_pd: float
    u_pi: float
    u_ff: float


class FuzzyJointController:
    """PI+PD (or PD-only) fuzzy controller of one joint. Call :meth:`step` once per sample."""

    def __init__(self, params: ControllerParams):
        if params.controller_type not in ("pi_pd", "pd"):
            raise ValueError(f"controller_type = {params.controller_type!r}: expected pi_pd or pd")
        self.params = params
        self.fuzzy = params.fuzzy_system()
        self._F = self.fuzzy.evaluate_scalar
        self._use_pi = params.controller_type == "pi_pd"
        self._sf1, self._sf2, self._sfu = params.pd_sf_e, params.pd_sf_de, params.pd_sf_u
        self._sf3, self._sf4, self._sfdu = params.pi_sf_e, params.pi_sf_de, params.pi_sf_du
        # The paper uses the same input scaling in both parts (SF1 = SF3, SF2 = SF4): then both
        # parts
        # infer from the same normalized point and one evaluation serves both (same float, bit for
        # bit).
        self._shared_inputs = (self._sf1, self._sf2) == (self._sf3, self._sf4)
        self._limit = float(params.effort_limit)
        self._u_pi = 0.0
        self._k = 0
        #: The last sample's command was saturated / its PI increment was not accumulated.
        self.saturated = False
        self.windup_held = False
        #: Samples since construction or the last reset that were saturated / held the PI part.
        self.saturated_samples = 0
        self.windup_held_samples = 0

    @property
    def effort_limit(self) -> float:
        """Saturation of the command (N m); inf when there is none."""
        return self._limit if self._limit > 0.0 else math.inf

    @property
    def joint(self) -> str:
        return self.params.joint

    @property
    def controller_type(self) -> str:
        return self.params.controller_type

    def reset(self) -> None:
        """Back to the initial state: u_PI = 0, no sample taken."""
        self._u_pi = 0.0
        self._k = 0
        self.saturated = self.windup_held = False
        self.saturated_samples = 0
        self.windup_held_samples = 0

    @property
    def u_pi(self) -> float:
        """The PI part's accumulated torque u_PI after the last step (N m); 0 for "pd"."""
        return self._u_pi

    @property
    def samples(self) -> int:
        """Number of steps since construction or the last reset."""
        return self._k

    @property
    def state(self) -> dict:
        """Controller state: ``{"u_pi": N m, "samples": int}``."""
        return {"u_pi": self._u_pi, "samples": self._k}

    def set_state(self, u_pi: float, samples: int = 0) -> None:
        """Restore a state (e.g. to continue a run); ``u_pi`` in N m."""
        self._u_pi = float(u_pi) if self._use_pi else 0.0
        self._k = int(samples)

    def kernel_constants(self) -> list[float]:
        """The fused engine loop's view of this controller: SF1 SF2 SFu SF3 SF4 SFdu, PI on (0/1),
        PD and PI share their inputs (0/1). The loop does this class's arithmetic, in its order."""
        return [
            self._sf1,
            self._sf2,
            self._sfu,
            self._sf3,
            self._sf4,
            self._sfdu,
            1.0 if self._use_pi else 0.0,
            1.0 if self._shared_inputs else 0.0,
        ]

    def step(self, e: float, de: float, u_ff: float = 0.0) -> ControlOutput:
        """One sample: error ``e`` (rad), error rate ``de`` (rad/s), feed-forward ``u_ff``
        (N m)."""
        f_pd = self._F(self._sf1 * e, self._sf2 * de)
        u_pd = self._sfu * f_pd
        u_pi_prev = self._u_pi
        if self._use_pi:
            f_pi = f_pd if self._shared_inputs else self._F(self._sf3 * e, self._sf4 * de)
            self._u_pi += self._sfdu * f_pi
        self._k += 1
        u_ff = float(u_ff)
        u = u_pd + self._u_pi + u_ff
        lim = self._limit
        if lim <= 0.0 or -lim <= u <= lim:
            self.saturated = self.windup_held = False
            return ControlOutput(u, u_pd, self._u_pi, u_ff)
        # conditional integration: the increment is dropped when it deepens the saturation
        self.windup_held = (self._u_pi - u_pi_prev) * u > 0.0
        if self.windup_held:
            self._u_pi = u_pi_prev
            self.windup_held_samples += 1
            u = u_pd + self._u_pi + u_ff
        self.saturated = not (-lim <= u <= lim)
        if self.saturated:
            self.saturated_samples += 1
            u = min(max(u, -lim), lim)
        return ControlOutput(u, u_pd, self._u_pi, u_ff)
