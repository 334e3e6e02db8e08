"""``fishaware sim``: run a scenario and write metrics, a report and plots to a new run folder."""

from __future__ import annotations

import argparse
import sys
from datetime import datetime
from pathlib import Path

from fishaware.config import ConfigError
from sim_tests.scenario import DEFAULT_SCENARIO, load_scenario, scenario_names


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the subcommand's options."""
    parser.add_argument(
        "--scenario",
        default=DEFAULT_SCENARIO,
        help=f"shipped scenario name ({', '.join(scenario_names())}) or a YAML file "
        f"(default {DEFAULT_SCENARIO})",
    )
    parser.add_argument("--seed", type=int, default=None, help="random seed (default: scenario's)")
    parser.add_argument("--duration", type=float, default=None, help="simulated seconds")
    parser.add_argument("--out", default="runs", help="parent folder of the run folder")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def new_run_dir(parent: Path, scenario: str, seed: int, now: datetime) -> Path:
    """A run folder that did not exist before: ``<parent>/<timestamp>_<scenario>_s<seed>[_k]``."""
    base = f"{now:%Y%m%d-%H%M%S}_{scenario}_s{seed}"
    parent.mkdir(parents=True, exist_ok=True)
    for k in range(1, 10000):
        d = parent / (base if k == 1 else f"{base}_{k}")
        try:
            d.mkdir()
        except FileExistsError:
            continue
        return d
    raise RuntimeError(f"could not create a new run folder under {parent}")


def run(args: argparse.Namespace) -> int:
    """Run the scenario; 0 on success, 2 on a configuration error."""
    from tqdm import tqdm

    from sim_tests.report import write_run
    from sim_tests.runner import run_scenario

    try:
        cfg = load_scenario(args.scenario)
    except ConfigError as exc:
        print(f"fishaware sim: {exc}", file=sys.stderr)
        return 2
    if args.duration is not None and not args.duration > 0:
        print(
            f"fishaware sim: --duration: expected a number > 0, found {args.duration}",
            file=sys.stderr,
        )
        return 2
    seed = cfg.seed if args.seed is None else args.seed
    duration = cfg.duration_s if args.duration is None else args.duration
    out = new_run_dir(Path(args.out), cfg.name, seed, datetime.now())
    with tqdm(
        total=round(duration, 3),
        unit="sim s",
        desc=cfg.name,
        disable=args.quiet,
        bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]",
    ) as bar:
        res = run_scenario(cfg, seed, duration, on_step=bar.update)
    write_run(res, out, plots=not args.no_plots)
    m = res.metrics
    clear = m["min_clearance_body_lengths"]
    print(
        f"{cfg.name} seed {seed}: {m['duration_s']:.0f} s simulated at "
        f"{m['sim_real_time_factor']:.1f}x real time; min clearance "
        f"{'n/a' if clear is None else f'{clear:.2f}'} BL, below standoff "
        f"{100 * m['time_below_standoff_fraction']:.0f} % of the time, "
        f"{m['startle_events']} startle events, task progress {100 * m['task_progress']:.0f} %"
    )
    print(f"wrote {out}/ (metrics.json, report.md{'' if args.no_plots else ', plots'})")
    return 0
