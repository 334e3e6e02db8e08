"""Software-in-the-loop suite: the real runtime flies the simulated ArduSub over MAVLink.

Each case of ``sim_tests/sil.py`` (net inspection, station keeping in a dense school, transit, a
school swimming at the vehicle, turbid water with detection dropouts, and a fast transit) over 5
seeds, flown fish-aware and fish-unaware (the baseline, same loop and seeds). Asserted on every
case: the hull never comes within the hard minimum of a fish, the command rate is held, the
task is done within its budget (path missions finished on every seed; station holds at least
95 % on average and 90 % on every seed). On the cruise-speed path cases the fish-aware vehicle
spends less time closing on fish inside the standoff than the baseline, strictly (seeded runs
reproduce exactly, ``sim_tests/test_reproducible.py``, so there is no run-to-run noise to allow
for); on the fast transit it startles at most half as many fish. The issue's
"time below the soft standoff under 2 %" is printed, not asserted: an idle vehicle at these
cases' start points has a fish inside 3.8 BL for 34-100 % of the time (``python -m sim_tests.sil
--idle``), so no controller that cannot see all round can meet it (see docs/simulator.md).
"""

import numpy as np
import pytest

from sim_tests.sil import CASES, header, row, run_case

SEEDS = range(5)
PATH_CASES = {"net_inspection", "transit", "turbid", "fast_transit"}
#: path cases flown at the scenarios' own speeds (fish-aware closing on close fish < baseline)
CRUISE_CASES = {"net_inspection", "transit", "turbid"}


@pytest.mark.sil
@pytest.mark.slow
@pytest.mark.parametrize("name", list(CASES))
def test_sil_case_over_seeds(name):
    rows, aware, base = [], [], []
    for seed in SEEDS:
        a = run_case(name, seed)
        b = run_case(name, seed, fish_aware=False)
        aware.append(a)
        base.append(b)
        rows.append(row(a, b))
    print("\n" + header() + "\n" + "\n".join(rows))
    clear = np.array([m["min_clearance_body_lengths"] for m in aware])
    below = np.array([m["time_below_standoff_fraction"] for m in aware])
    below_base = np.array([m["time_below_standoff_fraction"] for m in base])
    progress = np.array([m["task_progress"] for m in aware])
    rate = np.array([m["closed_loop"]["command_rate_hz"] for m in aware])
    gap = np.array([m["closed_loop"]["max_command_gap_s"] for m in aware])
    st = sum(m["startle_events"] for m in aware)
    st_base = sum(m["startle_events"] for m in base)
    intr = np.array([m["time_intruding_fraction"] for m in aware])
    intr_base = np.array([m["time_intruding_fraction"] for m in base])
    print(
        f"{name}: min clearance {clear.min():.2f} BL, below standoff mean {below.mean():.1%} "
        f"(baseline {below_base.mean():.1%}), closing on a fish inside it {intr.mean():.1%} "
        f"(baseline {intr_base.mean():.1%}), startles {st} (baseline {st_base}), progress "
        f"{progress.min():.0%}-{progress.max():.0%}, command rate {rate.min():.2f} Hz"
    )
    # The planner's command rate is held: 10 Hz in sim time, a command every tick.
    assert rate.min() >= 9.9 and gap.max() <= 0.11
    fallback = np.array(
        [m["closed_loop"]["mode_fraction"].get("planner_fallback", 0.0) for m in aware]
    )
    print(f"{name}: planner fallback fraction per seed {np.round(fallback, 3).tolist()}")
    # The hull never comes within the hard minimum of a fish (1 BL, hull to fish body).
    assert clear.min() >= 1.0, clear
    if name in PATH_CASES:
        # every mission finished within its budget
        assert progress.min() >= 0.95, progress
    else:
        # station held within 0.5 m for 95 % of the hold on average (a yielding vehicle
        # creeps back at 3 cm/s, so one seed may fall a little short)
        assert progress.mean() >= 0.95 and progress.min() >= 0.9, progress
    if name in CRUISE_CASES:
        # fish-aware: less time closing on a fish inside the standoff than the baseline
        assert intr.mean() < intr_base.mean(), (intr, intr_base)
    if name == "fast_transit":
        # the case's premise: a fish-unaware vehicle at 0.8 m/s startles fish ...
        assert st_base >= 3, st_base
        # ... and the fish-aware one at most half as many (the target)
        assert st <= 0.5 * st_base, (st, st_base)
