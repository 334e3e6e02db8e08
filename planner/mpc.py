"""The fish-aware MPC: ``Planner.solve(state, fish, reference, now_s) -> PlanResult``.

Each tick: check the inputs, compute standoffs and the slowdown, pick the fish that matter
(``planner.fish.select_fish``), linearise every distance constraint around the previous plan
(shifted to this tick) into a half-space, solve the sparse QP with OSQP (structure built once per
fish-slot bucket, numbers updated with ``update()``, warm-started), repeat up to
``max_scp_iterations`` times while the plan still moves (sequential convex programming), then
verify the plan against the exact hard minimum of every fish. A plan that fails any step is
replaced by ``planner.fallback.safe_command``; the result always says which status it had.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from enum import Enum

import numpy as np

from fishaware.frames import FloatArray, Frame
from fishaware.rig import VehicleBodyConfig
from fishaware.types import (
    CommandKind,
    FishForecast,
    IntArray,
    MissionReference,
    VehicleState,
    VelocityCommand,
)
from planner.config import PlannerConfig
from planner.crowd import yield_velocity
from planner.detour import shape_reference
from planner.fallback import safe_command
from planner.fish import (
    approach_bounds,
    braking_hard_minima,
    braking_path,
    check_forecast,
    fish_positions_now,
    hard_bounds,
    select_fish,
    speed_scale,
    standoff_m,
)
from planner.linearise import fish_normals, net_normals, travel_directions
from planner.model import NU, NX, pack_theta, planning_model
from planner.problem import MPCProblem, stage_limits
from planner.qp import MPCQP, QPSolution

#: Fish-slot buckets: the QP for k fish uses the smallest bucket >= k (each built once, lazily).
SLOT_BUCKETS = (0, 2, 4, 6, 8, 12, 16, 24, 32, 40, 50, 64, 96, 128, 192, 256, 384, 500)


class PlanStatus(Enum):
    """Outcome of one solve. Only OK sends the MPC's plan; every other status sends a fallback."""

    OK = "ok"
    INFEASIBLE = "infeasible"
    NOT_CONVERGED = "not_converged"
    OVER_BUDGET = "over_budget"
    INVALID_INPUT = "invalid_input"
    UNSAFE_PLAN = "unsafe_plan"


@dataclass(frozen=True, slots=True)
class PlanResult:
    """What one planner tick decided.

    Attributes:
        status: PlanStatus.
        command: the velocity command to send (world NED velocity + yaw rate); its ``reason``
            is "mpc", "yield" (the closed-form creep of ``planner.crowd`` while yielding to a
            school at the vehicle: ``PlannerConfig.crowd_fish``), "hold" or "back_away".
        solve_time_s: wall time of the whole solve, s.
        times_s: (H,) stage times, s.
        path: (H, 4) planned ``north, east, down, yaw`` at ``times_s`` (m, rad); for a fallback
            the motion the safe command gives.
        velocity_m_s: (H, 3) planned velocities, world NED, m/s.
        controls: (H, 4) planned accelerations ``u_0..u_{H-1}`` (zeros for a fallback).
        min_clearance_bl: min over fish and stages of ``(distance - r_vehicle) / BL``; inf with
            no fish. Never below the hard minimum for an OK plan.
        min_hard_margin_m: min over fish and stages of ``distance - d_hard``, m (inf: no fish).
        active_fish_ids: (k,) track ids of the fish given constraints.
        speed_scale: the fish-aware slowdown factor used, 0..1.
        scp_iterations: QPs solved this tick.
        scp_converged: the last SCP step moved the plan less than ``scp_tolerance_m``.
        qp_status: OSQP's status text of the last QP ("" if none ran).
        qp_iterations: ADMM iterations summed over this tick's QPs.
        max_soft_violation_m: largest planned shortfall from a soft standoff, m.
        detail: one sentence on why a fallback was chosen ("" for OK).
        kind: what ``command`` is: PLAN (the MPC's plan), YIELD (the creep), HOLD or BACK_AWAY
            (the fallbacks of ``planner.fallback.safe_command``).
    """

    status: PlanStatus
    command: VelocityCommand
    solve_time_s: float
    times_s: FloatArray
    path: FloatArray
    velocity_m_s: FloatArray
    controls: FloatArray
    min_clearance_bl: float
    min_hard_margin_m: float
    active_fish_ids: IntArray
    speed_scale: float
    scp_iterations: int = 0
    scp_converged: bool = False
    qp_status: str = ""
    qp_iterations: int = 0
    max_soft_violation_m: float = 0.0
    detail: str = ""
    kind: CommandKind = CommandKind.PLAN

    @property
    def ok(self) -> bool:
        """True when the MPC's own plan is being sent."""
        return self.status is PlanStatus.OK


def _clearance(
    path_m: FloatArray, fish: FishForecast | None, d_hard: FloatArray | None, r_m: float
) -> tuple[float, float]:
    if fish is None or d_hard is None or len(fish) == 0:
        return float("inf"), float("inf")
    dist = np.linalg.norm(fish.position_m - path_m[None, :, :3], axis=2)
    clear = (dist - r_m) / fish.body_length_m[:, None]
    hard = d_hard if d_hard.ndim == 2 else d_hard[:, None]
    return float(np.min(clear)), float(np.min(dist - hard))


class Planner:
    """The stateful planner: keeps the previous plan for warm starts and linearisation.

    Args:
        cfg: planner settings.
        body: vehicle size; ``hull_radius_m`` is the vehicle radius in every standoff.
    """

    def __init__(self, cfg: PlannerConfig, body: VehicleBodyConfig | None = None) -> None:
        self.cfg = cfg
        self.r_vehicle_m = (body or VehicleBodyConfig()).hull_radius_m
        self.model = planning_model(cfg)
        self._qps: dict[int, MPCQP] = {}
        self._prev: tuple[FloatArray, FloatArray, FloatArray] | None = None  # times, X, U
        self._u_prev = np.zeros(NU)
        self._last_fish_s = -np.inf  # when a fish was last in the forecast (blind-side limit)
        self._crowd = False  # yielding to a school at the vehicle (crowd_fish)
        self._crowd_now_s = float("nan")  # the tick the crowd decision was made for
        # the standoffs of the last forecast seen: speed_scale and solve of one tick share them
        self._standoff_of: tuple[FishForecast, tuple[FloatArray, FloatArray]] | None = None
        self.last_problem: MPCProblem | None = None
        self.last_initial_guess: tuple[FloatArray, FloatArray] | None = None
        self.reach_speed_m_s = float(
            np.hypot(cfg.max_speed_horizontal_m_s, cfg.max_speed_vertical_m_s)
        )

    def horizon_times(self, now_s: float) -> FloatArray:
        """(H,) absolute times of the planned states x_1..x_H: ``now + dt * (1..H)``, s."""
        steps = np.arange(1, self.cfg.horizon_steps + 1, dtype=np.float64)
        return np.asarray(now_s + self.cfg.dt_s * steps, dtype=np.float64)

    def reset(self) -> None:
        """Forget the previous plan (after a mode change or a long pause)."""
        self._prev = None
        self._u_prev = np.zeros(NU)
        self._crowd = False
        self._crowd_now_s = float("nan")

    def qp_for(self, n_fish: int) -> MPCQP:
        """The QP with the smallest slot bucket that holds ``n_fish`` fish (built on first use)."""
        slots = next((b for b in SLOT_BUCKETS if b >= n_fish), n_fish)
        if slots not in self._qps:
            self._qps[slots] = MPCQP(self.model, self.cfg, slots, self.r_vehicle_m)
        return self._qps[slots]

    def speed_scale(self, state: VehicleState, fish: FishForecast, now_s: float) -> float:
        """The fish-aware slowdown to pass to ``MissionTracker.reference`` (1.0 on bad data)."""
        if check_forecast(fish, fish.times_s) is not None or not _state_ok(state):
            return 1.0
        if self.crowded(state.position_m, fish, now_s):
            return 0.0  # yielding: the mission waits
        return speed_scale(
            state.position_m, state.velocity_m_s, fish, now_s, self.cfg, self.r_vehicle_m
        )

    def _standoff(self, fish: FishForecast) -> tuple[FloatArray, FloatArray]:
        """``standoff_m`` of ``fish``, computed once per forecast object."""
        if self._standoff_of is None or self._standoff_of[0] is not fish:
            self._standoff_of = (fish, standoff_m(fish, self.cfg, self.r_vehicle_m))
        return self._standoff_of[1]

    def crowded(self, position_m: FloatArray, fish: FishForecast, now_s: float) -> bool:
        """Whether the planner yields to a school at the vehicle this tick (``crowd_fish``).

        Counts the fish whose first forecast stage is inside its soft standoff of the vehicle:
        yielding starts at ``crowd_fish`` of them and ends below half that (hysteresis). Decided
        once per ``now_s`` (``speed_scale`` and ``solve`` of one tick agree).
        """
        cfg = self.cfg
        if now_s == self._crowd_now_s:
            return self._crowd
        inside = 0
        if cfg.crowd_fish > 0 and len(fish):
            d_soft_m = self._standoff(fish)[0]
            dist = np.linalg.norm(fish.position_m[:, 0] - np.asarray(position_m), axis=1)
            inside = int(np.count_nonzero(dist < d_soft_m[:, 0]))
        if cfg.crowd_fish <= 0:
            self._crowd = False
        elif self._crowd:
            self._crowd = 2 * inside >= cfg.crowd_fish
        else:
            self._crowd = inside >= cfg.crowd_fish
        self._crowd_now_s = now_s
        return self._crowd

    def solve(
        self,
        state: VehicleState,
        fish: FishForecast,
        reference: MissionReference,
        now_s: float,
    ) -> PlanResult:
        """Plan one tick. Never raises on bad data: a bad input gives INVALID_INPUT + fallback."""
        t_start = time.perf_counter()
        cpu_start = time.thread_time()  # the budget counts this thread's work, not the wait
        cfg = self.cfg
        times = self.horizon_times(now_s)
        fish_err = check_forecast(fish, times)
        problem = fish_err or _reference_problem(reference, times) or _state_problem(state)
        if problem is not None:
            # fish that passed their checks still steer the fallback (back away from them)
            good = fish if fish_err is None else None
            hard = self._standoff(fish)[1] if good is not None else None
            return self._fallback(
                PlanStatus.INVALID_INPUT, problem, state, good, hard, times, now_s, t_start
            )
        d_soft, d_hard = self._standoff(fish)
        x0 = np.concatenate(
            [state.position_m, [state.yaw_rad], state.velocity_m_s, [state.yaw_rate_rad_s]]
        )
        scale = speed_scale(
            state.position_m, state.velocity_m_s, fish, now_s, cfg, self.r_vehicle_m
        )
        if len(fish):
            self._last_fish_s = now_s
        in_school = now_s - self._last_fish_s <= cfg.blind_memory_s
        if self.crowded(state.position_m, fish, now_s):
            return self._yield(state, fish, reference, d_soft, d_hard, times, now_s, t_start)
        if in_school:
            # fish just outside the camera's view are closed on at v cos(half FOV): keep that
            # under what startles them
            scale = min(scale, cfg.school_speed_m_s / cfg.max_speed_horizontal_m_s)
        sel, _ = select_fish(fish, state.position_m, now_s, d_soft, self.reach_speed_m_s, cfg)
        qp = self.qp_for(len(sel))
        yaw_ref = reference.yaw_rad + 2 * np.pi * np.round(
            (x0[3] - reference.yaw_rad[0]) / (2 * np.pi)
        )
        F = fish.position_m[sel]
        ds, dh = d_soft[sel], d_hard[sel]
        if cfg.standoff_no_worse_than_hold and len(sel):
            hold = np.linalg.norm(fish.position_m[sel] - x0[None, None, :3], axis=2)
            ds = np.minimum(ds, np.maximum(hold, dh[:, None]))
        travel = travel_directions(reference, x0[:3])
        p_ref = shape_reference(reference.position_m, travel, x0[:3], F, ds)
        theta = pack_theta(self._u_prev, p_ref, yaw_ref, reference.velocity_m_s)
        q_track = self.model.q(theta)
        v_limit = None
        blind = None
        if in_school and cfg.blind_speed_m_s < cfg.max_speed_horizontal_m_s:
            # in a school, sideways, backward and vertical (unseen) speed stays low; faster
            # now, the bound follows braking at 90 % of the acceleration limits (QP feasible)
            c, s_ = np.cos(x0[3]), np.sin(x0[3])
            v_side, v_back = abs(-s_ * x0[4] + c * x0[5]), max(0.0, -(c * x0[4] + s_ * x0[5]))
            t_k = times - now_s
            brake = 0.9 * cfg.max_accel_horizontal_m_s2 * t_k
            bound = np.maximum(cfg.blind_speed_m_s, max(v_side, v_back) - brake)
            blind = (float(x0[3]), bound)
            v_limit = cfg.blind_speed_m_s
        cap, cap_v, cap_r = stage_limits(cfg, x0, scale, v_limit)
        self.last_problem = MPCProblem(x0, theta, F, ds, dh, cap, cap_v, cap_r, self.r_vehicle_m)
        brake_path = braking_path(x0[:3], x0[4:7], times - now_s, cfg)
        X_lin, U_lin = self._initial_guess(times, x0)
        self.last_initial_guess = (X_lin.copy(), U_lin.copy())
        converged = False
        iters = 0
        admm = 0
        while True:
            normals = fish_normals(X_lin[:, :3], F, x0[:3], dh)
            net = net_normals(X_lin[:, :3], cfg)
            dh_k, relaxed = hard_bounds(normals, F, dh, brake_path, cfg, times - now_s)
            # a fish the vehicle cannot keep its hard minimum from comes first: escaping it
            # may close on another fish faster than the approach speed
            appr = None if relaxed else approach_bounds(
                normals, X_lin[:, :3], F, fish.body_length_m[sel], x0[4:7], times - now_s, cfg,
                self.r_vehicle_m,
            )  # fmt: skip
            qp.update(x0, q_track, cap, cap_v, cap_r, net, normals, F, ds, dh_k, appr, blind)
            qp.warm_start(qp.pack(X_lin, U_lin))
            sol = qp.solve()
            iters += 1
            admm += sol.iterations
            if not sol.solved and cfg.accept_inaccurate and sol.status == "solved inaccurate":
                # exact dynamics from the controls; the hard-bound check below still applies
                X_int = self.model.rollout(x0, sol.U)
                sol = dataclasses.replace(sol, X=X_int, solved=True)
            if not sol.solved:
                break
            step = float(np.max(np.abs(sol.X[:, :3] - X_lin[:, :3])))
            X_lin, U_lin = sol.X, sol.U
            converged = step < cfg.scp_tolerance_m
            over = (
                cfg.time_budget_s > 0
                and (
                    time.thread_time() - cpu_start > cfg.time_budget_s
                    or time.perf_counter() - t_start > cfg.stale_after_s
                )
            ) or (0 < cfg.max_admm_iterations_per_tick < admm)
            if converged or over or iters >= cfg.max_scp_iterations:
                break
        path = sol.X[:, :4]
        # checked against the bounds the QP enforced: d_hard, relaxed to the best escape where
        # that is all the vehicle can do, none beyond hard_horizon_s
        # (fish left out of the QP: the hard minimum within hard_horizon_s, or what braking
        # keeps where less)
        hard_all = braking_hard_minima(fish.position_m, d_hard, brake_path, times - now_s, cfg)
        hard_all[sel] = dh_k
        min_bl, margin = _clearance(path, fish, hard_all, self.r_vehicle_m)
        failure = _failure(
            sol, time.perf_counter() - t_start, time.thread_time() - cpu_start, admm, margin, cfg
        )
        if failure is not None:
            return self._fallback(
                failure[0],
                failure[1],
                state,
                fish,
                d_hard,
                times,
                now_s,
                t_start,
                iters,
                sol.status,
            )
        soft_short = 0.0
        if len(fish):
            dist = np.linalg.norm(fish.position_m - path[None, :, :3], axis=2)
            soft_short = float(max(0.0, np.max(d_soft - dist)))
        self._prev = (times, sol.X.copy(), sol.U.copy())
        self._u_prev = sol.U[0].copy()
        cmd = VelocityCommand(
            now_s, Frame.WORLD_NED, sol.X[0, 4:7].copy(), float(sol.X[0, 7]), "mpc"
        )
        return PlanResult(
            PlanStatus.OK,
            cmd,
            time.perf_counter() - t_start,
            times,
            path.copy(),
            sol.X[:, 4:7].copy(),
            sol.U.copy(),
            min_bl,
            margin,
            fish.track_id[sel].copy(),
            scale,
            iters,
            converged,
            sol.status,
            admm,
            soft_short,
            f"hard minimum out of reach at {relaxed} fish-stages: bound = what braking keeps"
            if relaxed
            else "",
        )

    def _initial_guess(self, times: FloatArray, x0: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The previous plan shifted to ``times``, or a constant-velocity rollout of ``x0``."""
        H = self.cfg.horizon_steps
        if self._prev is not None:
            t_prev, X_prev, U_prev = self._prev
            if times[0] - self.cfg.dt_s >= t_prev[0] - self.cfg.dt_s - 1e-9 and (
                times[0] <= t_prev[-1]
            ):
                X = np.stack([np.interp(times, t_prev, X_prev[:, j]) for j in range(NX)], axis=1)
                over = np.clip(times - t_prev[-1], 0.0, None)
                X[:, :4] += over[:, None] * X_prev[-1, 4:8]
                U = np.stack([np.interp(times, t_prev, U_prev[:, j]) for j in range(NU)], axis=1)
                U[over > 0] = 0.0
                return X, U
        U = np.zeros((H, NU))
        return self.model.rollout(x0, U), U

    def _yield(
        self,
        state: VehicleState,
        fish: FishForecast,
        reference: MissionReference,
        d_soft: FloatArray,
        d_hard: FloatArray,
        times: FloatArray,
        now_s: float,
        t_start: float,
    ) -> PlanResult:
        """The yield command (``planner.crowd``), checked like any plan, or the fallback."""
        cfg = self.cfg
        p0, v0 = state.position_m, state.velocity_m_s
        f_now = fish_positions_now(fish, now_s)
        v = yield_velocity(
            p0, reference.position_m[0], f_now, d_soft[:, 0], d_hard, cfg, self.r_vehicle_m
        )
        # the motion it gives: from the current velocity to v at 90 % of the limits
        t_rel = times - now_s
        p = braking_path(p0, v0 - v, t_rel, cfg) + t_rel[:, None] * v[None]
        path = np.concatenate([p, np.full((len(times), 1), state.yaw_rad)], axis=1)
        brake = braking_path(p0, v0, t_rel, cfg)
        hard = braking_hard_minima(fish.position_m, d_hard, brake, t_rel, cfg)
        min_bl, margin = _clearance(path, fish, hard, self.r_vehicle_m)
        inside = np.linalg.norm(fish.position_m[:, 0] - p0, axis=1) < d_soft[:, 0]
        detail = f"yielding: {int(np.count_nonzero(inside))} fish inside their standoff"
        if margin < -cfg.verify_tolerance_m:
            # a forecast comes closer to the creep than braking keeps: stop where braking
            # stops instead (meets every bound it relaxed to, by construction)
            v = np.zeros(3)
            p = brake
            path[:, :3] = p
            min_bl, margin = _clearance(path, fish, hard, self.r_vehicle_m)
            detail += "; stopping (the creep would cross a hard minimum)"
        self._prev = None  # the MPC restarts from a rollout when the school has passed
        self._u_prev = np.zeros(NU)
        vel = (
            np.diff(np.concatenate([p0[None], p]), axis=0)
            / np.diff(np.concatenate([[0.0], t_rel]))[:, None]
        )
        return PlanResult(
            PlanStatus.OK,
            VelocityCommand(now_s, Frame.WORLD_NED, v, 0.0, "yield"),
            time.perf_counter() - t_start,
            times,
            path,
            vel,
            np.zeros((len(times), NU)),
            min_bl,
            margin,
            fish.track_id[inside].copy(),
            0.0,
            detail=detail,
            kind=CommandKind.YIELD,
        )

    def _fallback(
        self,
        status: PlanStatus,
        detail: str,
        state: VehicleState,
        fish: FishForecast | None,
        d_hard: FloatArray | None,
        times: FloatArray,
        now_s: float,
        t_start: float,
        iters: int = 0,
        qp_status: str = "",
    ) -> PlanResult:
        self.reset()
        pos = state.position_m
        cmd, away_from = safe_command(pos, fish, d_hard, now_s, self.cfg, self.r_vehicle_m)
        H = len(times)
        if np.all(np.isfinite(pos)):
            p = pos[None, :] + (times - now_s)[:, None] * cmd.velocity_m_s[None, :]
        else:
            p = np.full((H, 3), np.nan)
        yaw = state.yaw_rad if np.isfinite(state.yaw_rad) else 0.0
        path = np.concatenate([p, np.full((H, 1), yaw)], axis=1)
        min_bl, margin = _clearance(path, fish, d_hard, self.r_vehicle_m)
        return PlanResult(
            status,
            cmd,
            time.perf_counter() - t_start,
            times,
            path,
            np.repeat(cmd.velocity_m_s[None], H, axis=0),
            np.zeros((H, NU)),
            min_bl,
            margin,
            np.zeros(0, np.int64),
            1.0,
            iters,
            False,
            qp_status,
            0,
            0.0,
            detail,
            CommandKind.HOLD if away_from is None else CommandKind.BACK_AWAY,
        )


def _failure(
    sol: QPSolution,
    elapsed_s: float,
    cpu_s: float,
    admm: int,
    hard_margin_m: float,
    cfg: PlannerConfig,
) -> tuple[PlanStatus, str] | None:
    """Why this tick's plan may not be sent, or None when it may.

    ``elapsed_s`` is the solve's wall-clock time, ``cpu_s`` the planning thread's CPU time.
    """
    if not sol.solved:
        if "infeasible" in sol.status and "dual" not in sol.status:
            return PlanStatus.INFEASIBLE, f"OSQP: {sol.status}"
        if "time limit" in sol.status:
            return PlanStatus.OVER_BUDGET, f"OSQP: {sol.status}"
        return PlanStatus.NOT_CONVERGED, f"OSQP: {sol.status}"
    if 0 < cfg.max_admm_iterations_per_tick < admm:
        return (
            PlanStatus.OVER_BUDGET,
            f"solver work {admm} OSQP iterations, budget {cfg.max_admm_iterations_per_tick}",
        )
    if cfg.time_budget_s > 0 and cpu_s > cfg.time_budget_s:
        budget_ms = cfg.time_budget_s * 1e3
        return (
            PlanStatus.OVER_BUDGET,
            f"solve used {cpu_s * 1e3:.1f} ms of CPU, budget {budget_ms:.1f} ms",
        )
    if elapsed_s > cfg.stale_after_s:
        return (
            PlanStatus.OVER_BUDGET,
            f"plan {elapsed_s * 1e3:.1f} ms old when solved, stale after "
            f"{cfg.stale_after_s * 1e3:.1f} ms (its first stage)",
        )
    if hard_margin_m < -cfg.verify_tolerance_m:
        return (
            PlanStatus.UNSAFE_PLAN,
            f"plan crosses a hard minimum by {-hard_margin_m * 100:.1f} cm",
        )
    return None


def _state_ok(state: VehicleState) -> bool:
    return _state_problem(state) is None


def _state_problem(state: VehicleState) -> str | None:
    if not np.all(np.isfinite(state.position_m)) or not np.isfinite(state.yaw_rad):
        return "VehicleState.pose: expected a finite position and heading, found NaN or inf"
    if not state.position_valid:
        return "VehicleState.position_valid: expected a horizontal position estimate, found none"
    return None


def _reference_problem(reference: MissionReference, times: FloatArray) -> str | None:
    if len(reference.times_s) != len(times) or not np.allclose(reference.times_s, times, atol=1e-6):
        return (
            f"MissionReference.times_s: expected the planner's {len(times)} stage times "
            f"starting {times[0]:.3f} s, found {len(reference.times_s)}"
        )
    return None
