"""One horizon's convexified MPC problem as a sparse OSQP QP: structure built once, numbers updated.

Variables ``z = [x_1..x_H (8H), u_0..u_{H-1} (4H), s_fish (slots * H), s_net (H), s_depth (H)]``.
Rows, in order (what changes each tick in the last column):

=====================  =========================================================  ======
block                  row                                                        change
=====================  =========================================================  ======
dynamics (8H)          ``x_{k+1} - A x_k - B u_k = 0`` (``= A x_0`` at k = 0)      bounds
horizontal speed (4H)  ``|c_j . v_xy| <= b``, 4 directions (an octagon)           bounds
vertical, yaw rate     ``|v_down| <= v_max``, ``|yaw_rate| <= r_max``             bounds
blind side (2H)        ``|v . right| <= b``, ``v . forward >= -b`` (heading now)   values
acceleration (4H)      ``|u| <= a_max`` per axis                                  no
depth (2H)             ``down + s_depth >= min``, ``down - s_depth <= max``       no
net (H)                ``n_k . (p_xy - c) - s_net <= R - margin - r_vehicle``     values
fish (slots * H)       ``n_ik . (p_k - f_ik) + s_ik >= d_soft_ik``                values
approach (slots * H)   ``n_ik . v_k >= -v_approach`` (fish within approach range)  values
slack (slots*H + 2H)   ``0 <= s_ik <= d_soft_ik - d_hard_i``; ``s_net, s_depth >= 0``  bounds
=====================  =========================================================  ======

The hard minimum needs no rows of its own: capping each fish slack at ``d_soft - d_hard`` makes
the soft row imply ``n . (p - f) >= d_hard``. ``n`` are unit normals at the linearisation point:
the fish half-spaces are conservative (a point in one is outside the ball), the net half-space
is the tangent of a convex set. Unused fish slots keep their entries in the sparsity pattern
with value 0 and open bounds, so one structure serves every fish count up to ``slots``. OSQP
(1.x) takes ``Ax`` in the CSC order of the matrix given at setup; ``_order`` maps our entry
list to that order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp

from fishaware.frames import FloatArray
from planner.config import PlannerConfig
from planner.model import NU, NX, PlanningModel

_DIRS = np.array([[np.cos(a), np.sin(a)] for a in np.arange(4) * np.pi / 4])
#: Inscribed octagon: |c_j . v| <= v_max cos(22.5 deg) keeps every vertex inside the circle.
OCTAGON_FACTOR = float(np.cos(np.pi / 8))
INF = np.inf


@dataclass(frozen=True, slots=True)
class QPSolution:
    """What one OSQP solve gave.

    Attributes:
        status: OSQP status name (e.g. "solved", "primal infeasible").
        solved: True only for OSQP_SOLVED.
        X: (H, 8) states x_1..x_H.
        U: (H, 4) controls u_0..u_{H-1}.
        s_fish: (n_slots, H) fish slacks, m.
        iterations: ADMM iterations.
        run_time_s: OSQP's own run time, s.
        z: the whole primal vector (for warm starts).
    """

    status: str
    solved: bool
    X: FloatArray
    U: FloatArray
    s_fish: FloatArray
    iterations: int
    run_time_s: float
    z: FloatArray


class MPCQP:
    """The sparse QP of one horizon with room for ``n_slots`` fish."""

    def __init__(self, model: PlanningModel, cfg: PlannerConfig, n_slots: int, r_vehicle_m: float):
        H = cfg.horizon_steps
        self.cfg, self.model, self.H, self.n_slots = cfg, model, H, n_slots
        self.r_vehicle_m = r_vehicle_m
        self.off_u = NX * H
        self.off_s = (NX + NU) * H
        self.off_net = self.off_s + n_slots * H
        self.off_dep = self.off_net + H
        self.n = self.off_dep + H
        rows: list[int] = []
        cols: list[int] = []
        vals: list[float] = []
        lo: list[float] = []
        hi: list[float] = []
        row = 0

        def add(r: int, c: int, v: float) -> int:
            rows.append(r)
            cols.append(c)
            vals.append(v)
            return len(vals) - 1

        def xi(k: int, j: int) -> int:  # state x_{k+1}, component j
            return NX * k + j

        def ui(k: int, j: int) -> int:
            return self.off_u + NU * k + j

        A, B = model.A, model.B
        # dynamics
        for k in range(H):
            for j in range(NX):
                add(row, xi(k, j), 1.0)
                if k > 0:
                    for c in np.flatnonzero(A[j]):
                        add(row, xi(k - 1, int(c)), -float(A[j, c]))
                for c in np.flatnonzero(B[j]):
                    add(row, ui(k, int(c)), -float(B[j, c]))
                lo.append(0.0)
                hi.append(0.0)
                row += 1
        self._rows_speed = row
        for k in range(H):
            for d in _DIRS:
                for j in range(2):
                    if abs(d[j]) > 1e-12:
                        add(row, xi(k, 4 + j), float(d[j]))
                lo.append(-1.0)
                hi.append(1.0)
                row += 1
        self._rows_vz_r = row
        vz, rmax = cfg.max_speed_vertical_m_s, np.deg2rad(cfg.max_yaw_rate_deg_s)
        for k in range(H):
            for j, lim in ((6, vz), (7, rmax)):
                add(row, xi(k, j), 1.0)
                lo.append(-lim)
                hi.append(lim)
                row += 1
        self._rows_blind = row
        self._blind_idx = np.empty((H, 2, 2), dtype=np.int64)
        for k in range(H):
            for r in range(2):
                for j in range(2):
                    self._blind_idx[k, r, j] = add(row, xi(k, 4 + j), 0.0)
                lo.append(-INF)
                hi.append(INF)
                row += 1
        amax = (
            cfg.max_accel_horizontal_m_s2,
            cfg.max_accel_horizontal_m_s2,
            cfg.max_accel_vertical_m_s2,
            np.deg2rad(cfg.max_yaw_accel_deg_s2),
        )
        for k in range(H):
            for j in range(NU):
                add(row, ui(k, j), 1.0)
                lo.append(-amax[j])
                hi.append(amax[j])
                row += 1
        for k in range(H):
            add(row, xi(k, 2), 1.0)
            add(row, self.off_dep + k, 1.0)
            lo.append(cfg.min_depth_m)
            hi.append(INF)
            row += 1
            add(row, xi(k, 2), 1.0)
            add(row, self.off_dep + k, -1.0)
            lo.append(-INF)
            hi.append(cfg.max_depth_m)
            row += 1
        self._rows_net = row
        self._net_idx = np.empty((H, 2), dtype=np.int64)
        for k in range(H):
            for j in range(2):
                self._net_idx[k, j] = add(row, xi(k, j), 1.0)
            add(row, self.off_net + k, -1.0)
            lo.append(-INF)
            hi.append(INF)
            row += 1
        self._rows_soft = row
        self._soft_idx = np.empty((n_slots, H, 3), dtype=np.int64)
        for i in range(n_slots):
            for k in range(H):
                for j in range(3):
                    self._soft_idx[i, k, j] = add(row, xi(k, j), 1.0)
                add(row, self.off_s + i * H + k, 1.0)
                lo.append(-INF)
                hi.append(INF)
                row += 1
        self._rows_appr = row
        self._appr_idx = np.empty((n_slots, H, 3), dtype=np.int64)
        for i in range(n_slots):
            for k in range(H):
                for j in range(3):
                    self._appr_idx[i, k, j] = add(row, xi(k, 4 + j), 1.0)
                lo.append(-INF)
                hi.append(INF)
                row += 1
        self._rows_slack = row
        for col in range(self.off_s, self.n):
            add(row, col, 1.0)
            lo.append(0.0)
            hi.append(INF)
            row += 1
        self.m = row
        self._vals = np.asarray(vals, dtype=float)
        self._l0 = np.asarray(lo, dtype=float)
        self._u0 = np.asarray(hi, dtype=float)
        ids = sp.coo_matrix(
            (np.arange(1, len(vals) + 1, dtype=float), (rows, cols)), shape=(self.m, self.n)
        ).tocsc()
        ids.sort_indices()
        self._order = ids.data.astype(np.int64) - 1
        A_csc = sp.csc_matrix((self._vals[self._order], ids.indices, ids.indptr), (self.m, self.n))

        n_slack = self.n - self.off_s
        P_slack = sp.identity(n_slack, format="csc") * (2.0 * cfg.slack_quadratic_weight)
        self._P = sp.block_diag([model.P, P_slack], format="csc")
        self._q_slack = np.full(n_slack, cfg.slack_linear_weight)
        self._solver = osqp.OSQP()
        self._solver.setup(
            sp.triu(self._P, format="csc"),
            np.zeros(self.n),
            A_csc,
            self._l0,
            self._u0,
            eps_abs=cfg.osqp_eps_abs,
            eps_rel=cfg.osqp_eps_rel,
            max_iter=cfg.osqp_max_iter,
            polishing=cfg.osqp_polish,
            warm_starting=True,
            verbose=False,
            time_limit=min(cfg.stale_after_s, 1e10),  # wall clock: OSQP has no CPU timer
        )

    def update(
        self,
        x0: FloatArray,
        q_track: FloatArray,
        speed_cap_m_s: FloatArray,
        vertical_cap_m_s: FloatArray,
        yaw_rate_cap_rad_s: FloatArray,
        net_normal: FloatArray,
        fish_normal: FloatArray,
        fish_pos_m: FloatArray,
        d_soft_m: FloatArray,
        d_hard_m: FloatArray,
        approach_lo_m_s: FloatArray | None = None,
        blind: tuple[float, FloatArray] | None = None,
    ) -> None:
        """Write this tick's numbers into the QP.

        Args:
            x0: (8,) current state.
            q_track: (12H,) tracking cost linear term.
            speed_cap_m_s: (H,) horizontal speed limit per stage (after the slowdown), m/s.
            vertical_cap_m_s: (H,) vertical speed limit per stage, m/s.
            yaw_rate_cap_rad_s: (H,) yaw rate limit per stage, rad/s.
            net_normal: (H, 2) unit horizontal normals from the pen centre.
            fish_normal: (k, H, 3) unit normals from each fish to the linearisation point,
                ``k <= n_slots``; slots beyond ``k`` are switched off.
            fish_pos_m: (k, H, 3) predicted fish positions, world NED, m.
            d_soft_m: (k, H) soft standoff distances, m.
            d_hard_m: (k,) or (k, H) hard minimum distances, m (0: no hard minimum).
            approach_lo_m_s: (k, H) lower bounds on ``n_ik . v_k`` (minus the allowed closing
                speed; ``-inf`` where the fish is out of approach range), or None (no limit).
            blind: ``(heading_rad, bound_m_s (H,))``: sideways speed within ``+-bound`` and
                backward speed under ``bound`` at every stage, or None (no limit).
        """
        H, k_fish = self.H, len(fish_normal)
        if k_fish > self.n_slots:
            raise ValueError(f"MPCQP.update: {k_fish} fish for {self.n_slots} slots")
        vals = self._vals.copy()
        lo = self._l0.copy()
        hi = self._u0.copy()
        ax0 = self.model.A @ x0
        lo[:NX] = ax0
        hi[:NX] = ax0
        b = np.repeat(np.asarray(speed_cap_m_s) * OCTAGON_FACTOR, 4)
        sl = slice(self._rows_speed, self._rows_speed + 4 * H)
        lo[sl] = -b
        hi[sl] = b
        vr = np.stack([vertical_cap_m_s, yaw_rate_cap_rad_s], axis=1).ravel()
        sl = slice(self._rows_vz_r, self._rows_vz_r + 2 * H)
        lo[sl] = -vr
        hi[sl] = vr
        vals[self._net_idx] = net_normal
        c = np.asarray(self.cfg.pen_centre_m)
        r_eff = self.cfg.pen_radius_m - self.cfg.net_margin_m - self.r_vehicle_m
        hi[self._rows_net : self._rows_net + H] = r_eff + net_normal @ c
        b0 = self._rows_blind
        if blind is not None:
            psi, bound = blind
            fwd = np.array([np.cos(psi), np.sin(psi)])
            right = np.array([-np.sin(psi), np.cos(psi)])
            vals[self._blind_idx[:, 0, :]] = right
            vals[self._blind_idx[:, 1, :]] = fwd
            lo[b0 : b0 + 2 * H] = -np.repeat(np.asarray(bound), 2)
            hi[b0 : b0 + 2 * H : 2] = np.asarray(bound)
            hi[b0 + 1 : b0 + 2 * H : 2] = INF
        else:
            vals[self._blind_idx] = 0.0
            lo[b0 : b0 + 2 * H] = -INF
            hi[b0 : b0 + 2 * H] = INF
        vals[self._soft_idx] = 0.0
        vals[self._appr_idx] = 0.0
        if k_fish and approach_lo_m_s is not None:
            vals[self._appr_idx[:k_fish]] = fish_normal
            a0 = self._rows_appr
            lo[a0 : a0 + k_fish * H] = np.asarray(approach_lo_m_s).ravel()
        if k_fish:
            vals[self._soft_idx[:k_fish]] = fish_normal
            nf = np.einsum("ikj,ikj->ik", fish_normal, fish_pos_m)
            s0 = self._rows_soft
            lo[s0 : s0 + k_fish * H] = (d_soft_m + nf).ravel()
            # The hard minimum: the slack may not exceed d_soft - d_hard, so n.(p - f) >= d_hard.
            r0 = self._rows_slack
            dh = np.broadcast_to(
                np.asarray(d_hard_m, dtype=np.float64).reshape(k_fish, -1), (k_fish, H)
            )
            hi[r0 : r0 + k_fish * H] = np.maximum(d_soft_m - dh, 0.0).ravel()
        q = np.concatenate([q_track, self._q_slack])
        self._solver.update(q=q, l=lo, u=hi, Ax=vals[self._order])

    def warm_start(self, z: FloatArray) -> None:
        """Primal warm start (the previous plan, shifted to this tick)."""
        self._solver.warm_start(x=z)

    def pack(self, X: FloatArray, U: FloatArray) -> FloatArray:
        """A primal vector from states (H, 8) and controls (H, 4), slacks zero."""
        z = np.zeros(self.n)
        z[: self.off_u] = np.ravel(X)
        z[self.off_u : self.off_s] = np.ravel(U)
        return z

    def solve(self) -> QPSolution:
        """Run OSQP on the current numbers."""
        res: Any = self._solver.solve(raise_error=False)
        status_val = res.info.status_val
        solved = status_val == osqp.SolverStatus.OSQP_SOLVED
        H = self.H
        z = np.asarray(res.x, dtype=float)
        if not np.all(np.isfinite(z)):
            solved = False
            z = np.zeros(self.n)
        return QPSolution(
            status=str(res.info.status),
            solved=bool(solved),
            X=z[: self.off_u].reshape(H, NX),
            U=z[self.off_u : self.off_s].reshape(H, NU),
            s_fish=z[self.off_s : self.off_net].reshape(self.n_slots, H),
            iterations=int(res.info.iter),
            run_time_s=float(res.info.run_time),
            z=z,
        )
