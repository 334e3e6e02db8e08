"""The planning model, written once in casadi: dynamics, tracking cost and the QP derived from it.

State ``x = [north, east, down, yaw, v_north, v_east, v_down, yaw_rate]`` (m, rad, m/s, rad/s),
control ``u = [a_north, a_east, a_down, yaw_accel]`` (m/s^2, rad/s^2): a double integrator per
axis in world NED, discretised exactly with a zero-order hold over ``dt_s``. The planning model
is deliberately simpler than the simulator's (``sim_tests/vehicle.py``: body-frame lags, drag,
current), as the design asks.

The decision vector of one horizon is ``w = [x_1 .. x_H, u_0 .. u_{H-1}]`` (8H + 4H values).
The tracking cost ``J(w, theta)`` is a casadi expression; because it is quadratic in ``w``, its
Hessian is the QP's constant ``P`` and its gradient at ``w = 0`` is the QP's ``q(theta)``, both
derived by casadi (``hessian``/``jacobian``) from the same expression the reference NLP minimises.
``theta = [u_prev (4), p_ref (3H), yaw_ref (H), v_ref (3H)]``.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sp

from fishaware.frames import FloatArray
from planner.config import PlannerConfig

NX = 8
NU = 4


def stage_dynamics(dt_s: float) -> ca.Function:
    """Casadi function ``f(x, u) -> x_next`` of the exact zero-order-hold double integrator."""
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    pos, vel = x[0:4], x[4:8]
    x_next = ca.vertcat(pos + dt_s * vel + 0.5 * dt_s**2 * u, vel + dt_s * u)
    return ca.Function("f", [x, u], [x_next], ["x", "u"], ["x_next"])


def theta_size(horizon_steps: int) -> int:
    """Length of the cost parameter vector ``theta``."""
    return NU + 7 * horizon_steps


def pack_theta(
    u_prev: FloatArray, p_ref_m: FloatArray, yaw_ref_rad: FloatArray, v_ref_m_s: FloatArray
) -> FloatArray:
    """Stack ``u_prev (4,)``, ``p_ref (H, 3)``, ``yaw_ref (H,)``, ``v_ref (H, 3)`` into theta."""
    return np.concatenate(
        [np.ravel(u_prev), np.ravel(p_ref_m), np.ravel(yaw_ref_rad), np.ravel(v_ref_m_s)]
    )


class PlanningModel:
    """The casadi model of one planner configuration and the numbers derived from it.

    Attributes:
        A: (8, 8) discrete state matrix, the Jacobian of the dynamics w.r.t. ``x``.
        B: (8, 4) discrete input matrix, the Jacobian w.r.t. ``u``.
        P: (12H, 12H) constant Hessian of the tracking cost (scipy CSC, full).
        dynamics: casadi ``f(x, u)``.
        tracking_cost: casadi ``J(w, theta)``.
    """

    def __init__(self, cfg: PlannerConfig) -> None:
        self.cfg = cfg
        H = cfg.horizon_steps
        self.H = H
        self.dynamics = stage_dynamics(cfg.dt_s)
        xs = ca.SX.sym("x", NX)
        us = ca.SX.sym("u", NU)
        xn = self.dynamics(xs, us)
        jac = ca.Function("AB", [xs, us], [ca.jacobian(xn, xs), ca.jacobian(xn, us)])
        A, B = jac(np.zeros(NX), np.zeros(NU))
        self.A: FloatArray = np.asarray(A, dtype=float)
        self.B: FloatArray = np.asarray(B, dtype=float)

        w = ca.SX.sym("w", (NX + NU) * H)
        theta = ca.SX.sym("theta", theta_size(H))
        J = self._tracking_expr(w, theta)
        self.tracking_cost = ca.Function("J", [w, theta], [J], ["w", "theta"], ["J"])
        hess, _ = ca.hessian(J, w)
        hess_fun = ca.Function("P", [theta], [hess])
        self.P: sp.csc_matrix = sp.csc_matrix(hess_fun(np.zeros(theta_size(H))).sparse())
        grad0 = ca.substitute(ca.gradient(J, w), w, ca.DM.zeros(w.shape[0]))
        self._q_fun = ca.Function("q", [theta], [grad0])

    def _tracking_expr(self, w: Any, theta: Any) -> Any:
        cfg, H = self.cfg, self.H
        X = ca.reshape(w[: NX * H], NX, H)
        U = ca.reshape(w[NX * H :], NU, H)
        u_prev = theta[0:NU]
        p_ref = ca.reshape(theta[NU : NU + 3 * H], 3, H)
        yaw_ref = theta[NU + 3 * H : NU + 4 * H]
        v_ref = ca.reshape(theta[NU + 4 * H : NU + 7 * H], 3, H)
        wp = ca.DM(
            [
                cfg.weight_position_horizontal,
                cfg.weight_position_horizontal,
                cfg.weight_position_vertical,
            ]
        )
        wu = ca.DM([cfg.weight_accel, cfg.weight_accel, cfg.weight_accel, cfg.weight_yaw_accel])
        J = 0
        for k in range(H):
            scale = 1.0 + (cfg.terminal_weight_factor if k == H - 1 else 0.0)
            e_p = X[0:3, k] - p_ref[:, k]
            e_yaw = X[3, k] - yaw_ref[k]
            e_v = X[4:7, k] - v_ref[:, k]
            J += scale * (ca.dot(wp * e_p, e_p) + cfg.weight_yaw * e_yaw**2)
            J += cfg.weight_velocity * ca.dot(e_v, e_v) + cfg.weight_yaw_rate * X[7, k] ** 2
            J += ca.dot(wu * U[:, k], U[:, k])
            du = U[:, k] - (u_prev if k == 0 else U[:, k - 1])
            J += cfg.weight_smoothness * ca.dot(du, du)
        return J

    def q(self, theta: FloatArray) -> FloatArray:
        """Linear term of the tracking QP, ``grad J(0, theta)``, (12H,)."""
        return np.asarray(self._q_fun(theta), dtype=float).ravel()

    def rollout(self, x0: FloatArray, U: FloatArray) -> FloatArray:
        """States ``x_1..x_H`` (H, 8) from ``x0`` (8,) under controls ``U`` (H, 4), numpy."""
        out = np.empty((len(U), NX))
        x = np.asarray(x0, dtype=float)
        for k, u in enumerate(U):
            x = self.A @ x + self.B @ u
            out[k] = x
        return out


@lru_cache(maxsize=16)
def planning_model(cfg: PlannerConfig) -> PlanningModel:
    """The (cached) model of one configuration: building the casadi graph takes ~0.1 s."""
    return PlanningModel(cfg)
