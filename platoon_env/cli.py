"""Command line: ``platoon simulate car|train|single-car`` and ``platoon train CONFIG.toml``.

``car`` and ``train`` are the paper's two case studies (6 cars on the built-in road, 3 metro
trains of 6 carriages on the built-in line). Each writes ``DIR/records.h5`` (100 Hz),
``DIR/summary.json`` and the figures; with irregularity on (the default) it also runs the same
case on the smooth road or track into ``DIR/smooth/`` for the with/without comparison figures.
"""
from __future__ import annotations

import argparse
import json
import sys

CASES = {
    "car": "6 cars on the built-in 10 km road (ISO 8608 class B), the paper's car case",
    "train": "3 metro trains x 6 carriages on the built-in 9 km line, the paper's train case",
    "single-car": "one car on the built-in road under the leader's cruise control",
}


def _parser() -> argparse.ArgumentParser:
    from .control import TOPOLOGY_NAMES

    parser = argparse.ArgumentParser(prog="platoon", description="Car and train platoon simulations.")
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("simulate", help="run a case study and write records, figures and summary.json",
                         formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    sim.add_argument("case", choices=list(CASES), help="; ".join(f"{k}: {v}" for k, v in CASES.items()))
    sim.add_argument("--out", default=None, help="output directory (default runs/<case>)")
    sim.add_argument("--topology", default="PF", choices=list(TOPOLOGY_NAMES), help="communication topology")
    sim.add_argument("--controller", default="adaptive", choices=["adaptive", "acc", "path", "ploeg"],
                     help="follower spacing controller")
    sim.add_argument("--seed", type=int, default=2022, help="irregularity (and packet-loss) seed")
    sim.add_argument("--duration", type=float, default=None, help="simulated time [s] (default: to the route end)")
    sim.add_argument("--no-irregularity", action="store_true", help="smooth road or track")
    sim.add_argument("--no-compare", action="store_true", help="skip the smooth comparison run")
    sim.add_argument("--no-figures", action="store_true", help="write records and summary only")
    sim.add_argument("--headway", type=float, default=0.0,
                     help="constant time headway [s] on top of the standstill spacing (0: constant spacing)")
    sim.add_argument("--delay", type=float, default=0.0, help="V2V communication delay [s]")
    sim.add_argument("--packet-loss", type=float, default=0.0, help="V2V packet-loss probability [0, 1)")
    sim.add_argument("--control-period", type=float, default=0.01, help="control period [s]")
    sim.add_argument("--dt", type=float, default=1e-4, help="integration step [s]")
    sim.add_argument("--drive-mode", default="normal",
                     help="leader drive mode (cars: eco, normal, sport; trains: normal, fast)")
    sim.add_argument("--route", default=None, help="route file (.json or .csv) instead of the built-in one")
    sim.add_argument("--quiet", action="store_true", help="no progress bar")
    tr = sub.add_parser("train", help="train a parameter-sharing policy (SB3 PPO/SAC) from a TOML config",
                        description="Train from CONFIG.toml (see train/configs/); writes the model, its "
                                    "VecNormalize statistics, the resolved config, TensorBoard logs, checkpoints "
                                    "and evaluations into the config's out directory. Needs the train extra.")
    tr.add_argument("config", help="training configuration (TOML)")
    tr.add_argument("--resume", default=None, metavar="CHECKPOINT",
                    help="continue from a checkpoint (.zip from OUT/checkpoints, or a run directory)")
    tr.add_argument("--out", default=None, help="run directory (overrides the config's out)")
    tr.add_argument("--seed", type=int, default=None, help="seed (overrides the config's)")
    tr.add_argument("--total-timesteps", type=int, default=None, help="agent steps (overrides the config's)")
    tr.add_argument("--quiet", action="store_true", help="no progress bar or evaluation lines")
    return parser


def _train(args) -> int:
    from .training import train_from_file

    over = {k: v for k, v in (("out", args.out), ("seed", args.seed), ("total_timesteps", args.total_timesteps))
            if v is not None}
    from ._validation import ParameterError

    try:
        log = train_from_file(args.config, resume=args.resume, overrides=over, quiet=args.quiet)
    except ParameterError as e:  # a bad config or checkpoint: the message names it, no traceback
        print(f"platoon train: error: {e}", file=sys.stderr)
        return 2
    json.dump({k: v for k, v in log.items() if k != "final_evaluation"}, sys.stdout, indent=2)
    print()
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command == "train":
        return _train(args)

    from pathlib import Path

    from .route import load_route
    from .simulate import simulate_car_platoon, simulate_single_car, simulate_train_platoon

    out = Path(args.out or f"runs/{args.case}")
    route = load_route(args.route) if args.route else None
    if args.case == "single-car":
        summary = simulate_single_car(out, route=route, duration_s=args.duration, seed=args.seed,
                                      irregularity=not args.no_irregularity, dt_s=args.dt,
                                      drive_mode=args.drive_mode, progress=not args.quiet)
    else:
        run = simulate_car_platoon if args.case == "car" else simulate_train_platoon
        common = dict(topology=args.topology, controller=args.controller, route=route, duration_s=args.duration,
                      seed=args.seed, dt_s=args.dt, control_period_s=args.control_period, delay_s=args.delay,
                      packet_loss=args.packet_loss, drive_mode=args.drive_mode, headway_s=args.headway)
        summary = run(out, irregularity=not args.no_irregularity, progress=not args.quiet, **common)
        smooth = None
        if not args.no_irregularity and not args.no_compare:
            # the same duration as the main run, so that the figures overlay like with like
            smooth_common = {**common, "duration_s": summary["sim_time_s"]}
            run(out / "smooth", irregularity=False, progress=not args.quiet, **smooth_common)
            smooth = out / "smooth" / "records.h5"
        if not args.no_figures:
            from .plots import write_car_figures, write_train_figures

            write = write_car_figures if args.case == "car" else write_train_figures
            figures = write(out, out / "records.h5", smooth, route=route)
            summary["figures"] = [str(Path(f).name) for f in figures]
            (out / "summary.json").write_text(json.dumps(summary, indent=2))
    json.dump(summary, sys.stdout, indent=2)
    print()
    return 1 if summary["numerical_failure"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
