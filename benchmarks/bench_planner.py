"""Planner solve time at 5 / 20 / 50 fish: OSQP (real-time iteration and converged SCP) vs
casadi + IPOPT on the same problems, in the same run.

Scenario: a vehicle on a 0.3 m/s transit escorted by a school on a shell 3.5-5.5 m around it
(salmon keep a void around an ROV), every fish within reach of its standoff, so all of them get
constraints. Each tick the planner solves; IPOPT then solves the same ``MPCProblem`` from the
same initial guess. Wall time (perf_counter) and CPU time of the calling thread are reported:
the machine is shared, and CPU time is the less noisy of the two.

Run: ``.venv/bin/python benchmarks/bench_planner.py [--ticks 40] [--fish 5 20 50]``
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from fishaware.mission import MissionConfig, MissionTracker
from planner.config import PlannerConfig
from planner.mpc import Planner
from planner.problem import exact_cost, violations
from planner.reference_nlp import reference_nlp
from planner.synthetic import constant_velocity_forecast, school_around, vehicle_state


def run(n_fish: int, ticks: int, cfg: PlannerConfig, with_ipopt: bool, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    start = np.array([0.0, 0.0, 8.0])
    fp, fv, bl = school_around(rng, n_fish, start, 3.5, 5.5, speed_m_s=0.08)
    fv = fv + np.array([0.3, 0.0, 0.0])  # the school drifts along with the vehicle
    mission = MissionTracker(
        MissionConfig(kind="waypoints", waypoints_m=((40.0, 0.0, 8.0),), speed_m_s=0.3),
        start,
        0.0,
    )
    planner = Planner(cfg)
    model = planner.model
    x = np.concatenate([start, [0.0], [0.3, 0.0, 0.0], [0.0]])
    now = 0.0
    out: dict[str, list[float]] = {
        k: [] for k in ("wall", "cpu", "ip_wall", "ip_cpu", "rel", "viol", "k")
    }
    statuses: dict[str, int] = {}
    for tick in range(ticks + 3):
        times = planner.horizon_times(now)
        fish = constant_velocity_forecast(fp, fv, bl, times, 0.0)
        state = vehicle_state(x[:3], x[4:7], float(x[3]), float(x[7]), now)
        scale = planner.speed_scale(state, fish, now)
        ref = mission.reference(x[:3], now, times, scale)
        c0, w0 = time.thread_time(), time.perf_counter()
        res = planner.solve(state, fish, ref, now)
        w1, c1 = time.perf_counter(), time.thread_time()
        statuses[res.status.value] = statuses.get(res.status.value, 0) + 1
        if tick >= 3:  # the first ticks build the QP structures
            out["wall"].append(w1 - w0)
            out["cpu"].append(c1 - c0)
            out["k"].append(len(res.active_fish_ids))
            if with_ipopt and res.ok and planner.last_problem is not None:
                prob = planner.last_problem
                X0, U0 = planner.last_initial_guess  # type: ignore[misc]
                nlp = reference_nlp(cfg, len(prob.fish_m), planner.r_vehicle_m)
                c0 = time.thread_time()
                sol = nlp.solve(prob, X0, U0)
                out["ip_cpu"].append(time.thread_time() - c0)
                out["ip_wall"].append(sol.solve_time_s)
                if sol.success:
                    X = model.rollout(prob.x0, res.controls)
                    cq = exact_cost(model, prob, X, res.controls)
                    cn = exact_cost(model, prob, sol.X, sol.U)
                    out["rel"].append((cq - cn) / abs(cn))
                    vq, vn = violations(cfg, prob, X), violations(cfg, prob, sol.X)
                    worst = max(
                        float(np.max(vq[key][vn[key] <= 1e-3], initial=-np.inf)) for key in vq
                    )
                    out["viol"].append(worst)
        if res.ok:
            x = model.A @ x + model.B @ res.controls[0]
        else:
            x[4:7] = res.command.velocity_m_s
            x[:3] += cfg.dt_s * x[4:7]
        now += cfg.dt_s
    result = {k: np.asarray(v) for k, v in out.items()}
    result["statuses"] = statuses  # type: ignore[assignment]
    return result


def _ms(a: np.ndarray, q: float) -> str:
    return f"{1e3 * np.percentile(a, q):7.2f}" if len(a) else "    n/a"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=40)
    parser.add_argument("--fish", type=int, nargs="+", default=[5, 20, 50])
    args = parser.parse_args()
    rti = PlannerConfig(time_budget_s=0.0)
    scp = PlannerConfig(time_budget_s=0.0, max_scp_iterations=10, scp_tolerance_m=1e-3)
    load = os.getloadavg()
    print(
        f"load average {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} on {os.cpu_count()} CPUs; "
        f"{args.ticks} ticks per row, H = {rti.horizon_steps}, dt = {rti.dt_s} s"
    )
    header = (
        f"{'fish':>4} {'kept':>5} | {'solver':<22} | {'wall med':>8} {'wall p99':>8} | "
        f"{'cpu med':>8} {'cpu p99':>8} | statuses"
    )
    print(header)
    print("-" * len(header))
    summary = []
    for n in args.fish:
        a = run(n, args.ticks, rti, with_ipopt=True)
        b = run(n, args.ticks, scp, with_ipopt=False)
        kept = float(np.mean(a["k"]))
        for name, w, c, st in (
            ("OSQP RTI (1 QP/tick)", a["wall"], a["cpu"], a["statuses"]),
            ("OSQP SCP (<=10 QPs)", b["wall"], b["cpu"], b["statuses"]),
            ("casadi+IPOPT", a["ip_wall"], a["ip_cpu"], ""),
        ):
            print(
                f"{n:>4} {kept:5.1f} | {name:<22} | {_ms(w, 50)}  {_ms(w, 99)}  | "
                f"{_ms(c, 50)}  {_ms(c, 99)}  | {st}"
            )
        ratio = np.median(a["ip_cpu"]) / np.median(a["cpu"])
        ratio_scp = np.median(a["ip_cpu"]) / np.median(b["cpu"])
        rel = a["rel"]
        summary.append((n, ratio, ratio_scp, np.percentile(a["cpu"], 99), rel, a["viol"]))
        print("-" * len(header))
    print("\nIPOPT / OSQP median CPU time, and RTI plan vs IPOPT on the same problem (exact cost):")
    for n, ratio, ratio_scp, p99, rel, viol in summary:
        print(
            f"  {n:>2} fish: IPOPT/RTI {ratio:5.1f}x, IPOPT/SCP {ratio_scp:5.1f}x, RTI p99 "
            f"{1e3 * p99:.1f} ms; cost rel. diff median {np.median(rel):+.2e} "
            f"p95 {np.percentile(rel, 95):+.2e}; worst violation where IPOPT holds "
            f"{np.max(viol):+.4f} m"
        )


if __name__ == "__main__":
    main()
