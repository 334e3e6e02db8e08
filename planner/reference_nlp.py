"""The same MPC problem as a nonlinear program solved by casadi + IPOPT: the reference solution.

The NLP uses the exact (non-convex) distances where the QP has half-spaces:
``|p - f| + s >= d_soft`` (soft), ``|p - f|^2 >= d_hard^2`` (hard),
``|p_xy - c| - s_net <= R - margin - r_vehicle``, with the same casadi dynamics, tracking cost,
bounds and slack penalties as the QP (``planner.model``). It is for tests and benchmarks, not the
control loop.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from fishaware.frames import FloatArray
from planner.config import PlannerConfig
from planner.model import NU, NX, planning_model, theta_size
from planner.problem import MPCProblem, violations
from planner.qp import OCTAGON_FACTOR

_DIRS = [(float(np.cos(a)), float(np.sin(a))) for a in np.arange(4) * np.pi / 4]
_EPS = 1e-12


@dataclass(frozen=True, slots=True)
class NLPSolution:
    """IPOPT's answer: states (H, 8), controls (H, 4), status text, success, wall time (s)."""

    X: FloatArray
    U: FloatArray
    status: str
    success: bool
    solve_time_s: float
    iterations: int


class ReferenceNLP:
    """casadi + IPOPT on the exact problem for ``n_fish`` fish (built once, numbers per solve)."""

    def __init__(self, cfg: PlannerConfig, n_fish: int, r_vehicle_m: float) -> None:
        self.cfg, self.k, self.r_vehicle_m = cfg, n_fish, r_vehicle_m
        self.model = planning_model(cfg)
        H, k = cfg.horizon_steps, n_fish
        self.H = H
        w = ca.SX.sym("w", (NX + NU) * H)
        s_f = ca.SX.sym("s_f", k * H)
        s_n = ca.SX.sym("s_n", H)
        s_d = ca.SX.sym("s_d", H)
        x0 = ca.SX.sym("x0", NX)
        theta = ca.SX.sym("theta", theta_size(H))
        F = ca.SX.sym("F", 3 * k * H)
        ds = ca.SX.sym("ds", k * H)
        dh = ca.SX.sym("dh", k)
        cap = ca.SX.sym("cap", H)
        X = ca.reshape(w[: NX * H], NX, H)
        U = ca.reshape(w[NX * H :], NU, H)
        g: list[Any] = []
        lbg: list[float] = []
        ubg: list[float] = []

        def add(expr: Any, lo: float, hi: float) -> None:
            g.append(expr)
            lbg.append(lo)
            ubg.append(hi)

        x_prev = x0
        c = ca.DM(list(cfg.pen_centre_m))
        r_eff = cfg.pen_radius_m - cfg.net_margin_m - r_vehicle_m
        for t in range(H):
            xn = self.model.dynamics(x_prev, U[:, t])
            for j in range(NX):
                add(X[j, t] - xn[j], 0.0, 0.0)
            x_prev = X[:, t]
            for cx, cy in _DIRS:
                proj = cx * X[4, t] + cy * X[5, t]
                add(proj - cap[t] * OCTAGON_FACTOR, -ca.inf, 0.0)
                add(proj + cap[t] * OCTAGON_FACTOR, 0.0, ca.inf)
            add(X[2, t] + s_d[t], cfg.min_depth_m, ca.inf)
            add(X[2, t] - s_d[t], -ca.inf, cfg.max_depth_m)
            dxy = X[0:2, t] - c
            add(ca.sqrt(ca.dot(dxy, dxy) + _EPS) - s_n[t], -ca.inf, r_eff)
            for i in range(k):
                f = F[3 * (i * H + t) : 3 * (i * H + t) + 3]
                d2 = ca.dot(X[0:3, t] - f, X[0:3, t] - f)
                add(ca.sqrt(d2 + _EPS) + s_f[i * H + t] - ds[i * H + t], 0.0, ca.inf)
                add(d2 - dh[i] ** 2, 0.0, ca.inf)
        slack = ca.vertcat(s_f, s_n, s_d)
        J = self.model.tracking_cost(w, theta)
        J += cfg.slack_linear_weight * ca.sum1(slack) + cfg.slack_quadratic_weight * ca.dot(
            slack, slack
        )
        z = ca.vertcat(w, slack)
        params = ca.vertcat(x0, theta, F, ds, dh, cap)
        nlp = {"x": z, "p": params, "f": J, "g": ca.vertcat(*g)}
        opts: dict[str, Any] = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.max_iter": 1000,
            "ipopt.tol": 1e-8,
        }
        self._solver = ca.nlpsol("mpc_ref", "ipopt", nlp, opts)
        self._lbg, self._ubg = np.asarray(lbg), np.asarray(ubg)
        lbx = np.full(z.shape[0], -np.inf)
        ubx = np.full(z.shape[0], np.inf)
        amax = [
            cfg.max_accel_horizontal_m_s2,
            cfg.max_accel_horizontal_m_s2,
            cfg.max_accel_vertical_m_s2,
            np.deg2rad(cfg.max_yaw_accel_deg_s2),
        ]
        for t in range(H):
            for j, lim in (
                (6, cfg.max_speed_vertical_m_s),
                (7, np.deg2rad(cfg.max_yaw_rate_deg_s)),
            ):
                lbx[NX * t + j], ubx[NX * t + j] = -lim, lim
            for j in range(NU):
                lbx[NX * H + NU * t + j], ubx[NX * H + NU * t + j] = -amax[j], amax[j]
        lbx[(NX + NU) * H :] = 0.0
        self._lbx, self._ubx = lbx, ubx
        self.n_z = z.shape[0]

    def solve(self, problem: MPCProblem, X_init: FloatArray, U_init: FloatArray) -> NLPSolution:
        """Solve from the initial guess ``(X_init (H, 8), U_init (H, 4))``, slacks from it."""
        H, k = self.H, self.k
        if len(problem.fish_m) != k:
            raise ValueError(f"ReferenceNLP: built for {k} fish, given {len(problem.fish_m)}")
        v = violations(self.cfg, problem, X_init)
        z0 = np.concatenate(
            [
                np.ravel(X_init),
                np.ravel(U_init),
                np.maximum(v["soft"], 0.0).ravel(),
                np.maximum(v["net"], 0.0),
                np.maximum(v["depth"], 0.0),
            ]
        )
        params = np.concatenate(
            [
                problem.x0,
                problem.theta,
                np.ravel(problem.fish_m),
                np.ravel(problem.d_soft_m),
                problem.d_hard_m,
                problem.speed_cap_m_s,
            ]
        )
        t0 = time.perf_counter()
        lbx, ubx = self._lbx.copy(), self._ubx.copy()
        rows = NX * np.arange(H)
        ubx[rows + 6], ubx[rows + 7] = problem.vertical_cap_m_s, problem.yaw_rate_cap_rad_s
        lbx[rows + 6], lbx[rows + 7] = -problem.vertical_cap_m_s, -problem.yaw_rate_cap_rad_s
        res = self._solver(x0=z0, p=params, lbg=self._lbg, ubg=self._ubg, lbx=lbx, ubx=ubx)
        elapsed = time.perf_counter() - t0
        stats = self._solver.stats()
        z = np.asarray(res["x"]).ravel()
        return NLPSolution(
            z[: NX * H].reshape(H, NX),
            z[NX * H : (NX + NU) * H].reshape(H, NU),
            str(stats.get("return_status", "")),
            bool(stats.get("success", False)),
            elapsed,
            int(stats.get("iter_count", -1)),
        )


@lru_cache(maxsize=32)
def reference_nlp(cfg: PlannerConfig, n_fish: int, r_vehicle_m: float) -> ReferenceNLP:
    """A cached ReferenceNLP (building the casadi graph and IPOPT takes 0.1-2 s)."""
    return ReferenceNLP(cfg, n_fish, r_vehicle_m)
