"""Command line: ``platoon simulate car|train|single-car``, ``platoon train CONFIG.toml`` and
``platoon evaluate``.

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
    parser.add_argument(
        "--debug", action="store_true", help="show the Python traceback of an error instead of its one-line message"
    )
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser(
        "simulate",
        help="run a case study and write records, figures and summary.json",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    sim.add_argument("case", choices=list(CASES), help="; ".join(f"{k}: {v}" for k, v in CASES.items()))
    sim.add_argument("--out", default=None, help="output directory (default runs/<case>)")
    sim.add_argument("--topology", default="PF", choices=list(TOPOLOGY_NAMES), help="communication topology")
    sim.add_argument(
        "--controller",
        default="adaptive",
        choices=["adaptive", "acc", "path", "ploeg"],
        help="follower spacing controller",
    )
    sim.add_argument("--seed", type=int, default=2022, help="irregularity (and packet-loss) seed")
    sim.add_argument("--duration", type=float, default=None, help="simulated time [s] (default: to the route end)")
    sim.add_argument("--no-irregularity", action="store_true", help="smooth road or track")
    sim.add_argument("--no-compare", action="store_true", help="skip the smooth comparison run")
    sim.add_argument("--no-figures", action="store_true", help="write records and summary only")
    sim.add_argument(
        "--headway",
        type=float,
        default=0.0,
        help="constant time headway [s] on top of the standstill spacing (0: constant spacing)",
    )
    sim.add_argument("--delay", type=float, default=0.0, help="V2V communication delay [s]")
    sim.add_argument("--packet-loss", type=float, default=0.0, help="V2V packet-loss probability [0, 1)")
    sim.add_argument("--control-period", type=float, default=0.01, help="control period [s]")
    sim.add_argument(
        "--dt",
        default="paper",
        help="integration step [s], or paper (the paper's 0.1 ms) or training (the family's "
        "validated larger step, platoon_env.dynamics.steps)",
    )
    sim.add_argument(
        "--drive-mode", default="normal", help="leader drive mode (cars: eco, normal, sport; trains: normal, fast)"
    )
    sim.add_argument(
        "--actuator-lag",
        type=float,
        default=0.0,
        metavar="S",
        help="first-order lag [s] of the followers' powertrain and brakes (cars ~0.1, trains ~0.7)",
    )
    sim.add_argument("--jerk-limit", action="store_true", help="rate-limit the followers' acceleration command")
    sim.add_argument("--route", default=None, help="route file (.json or .csv) instead of the built-in one")
    sim.add_argument(
        "--leader-event",
        default=None,
        choices=["emergency-brake"],
        help="emergency-brake: the leader brakes at its maximum (from --leader-event-time, "
        "default when it first reaches the route's top speed); the run ends at standstill",
    )
    sim.add_argument("--leader-event-time", type=float, default=None, help="time of the leader event [s]")
    sim.add_argument(
        "--no-supervision",
        action="store_true",
        help="turn off the speed supervision of every vehicle (the leader stays platoon-aware)",
    )
    sim.add_argument("--quiet", action="store_true", help="no progress bar")
    sim.add_argument(
        "--parallel",
        default=None,
        choices=["mpi"],
        help="car and train: integrate the vehicles on MPI ranks (mpiexec -n K platoon simulate ...)",
    )
    sim.add_argument(
        "--mpi-grouping",
        default="whole",
        choices=["whole", "carriages"],
        help="with --parallel mpi: whole cars or trains per rank (fewest exchanges), or train: "
        "blocks of carriages, trains split across ranks (exact; states swapped at each cut)",
    )
    sim.add_argument(
        "--mpi-exchange-every",
        type=int,
        default=1,
        metavar="N",
        help="with --mpi-grouping carriages: substeps between two exchanges at a cut (= ghost "
        "carriages per cut side, 1-100)",
    )
    ev = sub.add_parser(
        "evaluate",
        help="run policies on a scenario suite; results, aggregates with 95 %% intervals, table and plots",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ev.add_argument(
        "--suite",
        action="append",
        default=None,
        metavar="NAME",
        help="scenario suite (repeatable), e.g. car-nominal; --list shows them",
    )
    ev.add_argument("--split", default="held-out", choices=["train", "validation", "held-out"], help="split")
    ev.add_argument(
        "--route",
        default=None,
        metavar="FILE",
        help="run the suites' conditions on this route (.json or .csv) instead of the split's",
    )
    ev.add_argument(
        "--policy",
        action="append",
        default=None,
        metavar="P",
        help="adaptive, acc, path, ploeg, random, a model path, pretrained:NAME or rllib:RUN_DIR, optionally as "
        "LABEL=P (entries with one label are aggregated as training seeds); repeatable",
    )
    ev.add_argument("--episodes", type=int, default=3, metavar="K", help="episodes (seeds) per scenario and policy")
    ev.add_argument(
        "--episode-length",
        type=float,
        default=None,
        metavar="S",
        help="episode length [s] (default: the suite's, 60 s)",
    )
    ev.add_argument(
        "--dt",
        default=None,
        metavar="S",
        help="dynamics integration step [s] for every policy (default: the env's, 0.1 ms), e.g. a "
        "trained policy's training step, or paper or training (each scenario's env fits the "
        "training step to its mass range)",
    )
    ev.add_argument("--out", default="runs/evaluate", metavar="DIR", help="output directory")
    ev.add_argument("--bootstrap-reps", type=int, default=2000, metavar="N", help="bootstrap resamples")
    ev.add_argument("--no-figures", action="store_true", help="no plots")
    ev.add_argument("--list", action="store_true", help="print the suites and the pretrained policies, and exit")
    ev.add_argument("--quiet", action="store_true", help="no progress bar")
    tr = sub.add_parser(
        "train",
        help="train a parameter-sharing policy (SB3 PPO/SAC, or RLlib with --backend rllib) from a TOML config",
        description="Train from CONFIG.toml (see train/configs/); writes the model, its "
        "VecNormalize statistics, the resolved config, TensorBoard logs, checkpoints "
        "and evaluations into the config's out directory. Needs the train extra.",
    )
    tr.add_argument("config", help="training configuration (TOML)")
    tr.add_argument(
        "--resume",
        default=None,
        metavar="CHECKPOINT",
        help="continue from a checkpoint (.zip from OUT/checkpoints, or a run directory)",
    )
    tr.add_argument("--out", default=None, help="run directory (overrides the config's out)")
    tr.add_argument("--seed", type=int, default=None, help="seed (overrides the config's)")
    tr.add_argument("--total-timesteps", type=int, default=None, help="agent steps (overrides the config's)")
    tr.add_argument(
        "--backend",
        default=None,
        choices=["sb3", "rllib"],
        help="sb3: Stable-Baselines3 in this process (the default); rllib: Ray RLlib multi-agent "
        "(rllib extra; the config's [rllib] table); overrides the config's backend",
    )
    tr.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="rllib: join the running Ray cluster at ADDR ('auto' or HOST:PORT) instead of a "
        "local Ray (overrides rllib.address)",
    )
    tr.add_argument("--quiet", action="store_true", help="no progress bar or evaluation lines")
    return parser


def _evaluate(parser: argparse.ArgumentParser, args) -> int:
    """``platoon evaluate``: check every option first (errors name it), then run."""
    from pathlib import Path

    from agents.resolve import BASELINES, PRETRAINED_PREFIX, RLLIB_PREFIX, list_pretrained

    from ._validation import ParameterError
    from .scenarios import SUITES
    from .scenarios.evaluate import evaluate, parse_policy_args, write_outputs

    if args.list:
        print("suites (name, version, family, conditions: description):")
        for s in SUITES.values():
            print(f"  {s.name:<16} v{s.version}  {s.family:<5}  {len(s.conditions)} conditions: {s.description}")
        have = list_pretrained()
        print("pretrained policies: " + (", ".join(f"pretrained:{n}" for n in have) if have else "none shipped"))
        print("baselines: " + ", ".join(BASELINES))
        return 0
    if not args.suite:
        parser.error("argument --suite: required (one or more of: " + ", ".join(SUITES) + ")")
    for name in args.suite:
        if name not in SUITES:
            parser.error(f"argument --suite: unknown suite {name!r}; allowed: {', '.join(SUITES)}")
    if not args.policy:
        parser.error("argument --policy: required (e.g. --policy adaptive)")
    if args.episodes < 1:
        parser.error(f"argument --episodes: {args.episodes} must be >= 1")
    if args.bootstrap_reps < 100:
        parser.error(f"argument --bootstrap-reps: {args.bootstrap_reps} must be >= 100")
    try:
        entries = parse_policy_args(args.policy)
    except ParameterError as e:
        parser.error(f"argument --policy: {e}")
    pretrained = list_pretrained()
    for e in entries:
        spec = e.spec
        if spec in BASELINES:
            continue
        if Path(spec).exists():
            from .training.trainer import checkpoint_files

            try:  # a model zip, or a run directory with one: named here, before any rollout
                checkpoint_files(spec)
            except ParameterError as err:
                parser.error(f"argument --policy: {err}")
            continue
        if spec.startswith(RLLIB_PREFIX):
            if Path(spec[len(RLLIB_PREFIX) :]).exists():
                continue
            parser.error(f"argument --policy: {spec!r}: no such run directory or checkpoint")
        if spec.startswith(PRETRAINED_PREFIX):
            if spec[len(PRETRAINED_PREFIX) :] in pretrained:
                continue
            parser.error(
                f"argument --policy: no pretrained policy {spec!r}; available: "
                f"{', '.join(pretrained) if pretrained else 'none shipped'}"
            )
        parser.error(
            f"argument --policy: {spec!r} is neither a baseline ({', '.join(BASELINES)}), nor "
            "pretrained:NAME, nor an existing model path"
        )
    suites = [SUITES[n] for n in args.suite]
    scenarios = [sc for s in suites for sc in s.scenarios(args.split)]
    most = min(len(sc.seeds) for sc in scenarios)
    if args.episodes > most:
        parser.error(f"argument --episodes: {args.episodes} is more than the {most} seeds of the {args.split} split")
    if args.route is not None:
        from .route import load_route

        try:
            route = load_route(args.route)
        except (ParameterError, OSError, ValueError) as e:
            parser.error(f"argument --route: {e}")
        want = {"car": "road", "train": "track"}
        for s in suites:
            if want[s.family] != route.kind:
                parser.error(
                    f"argument --route: {args.route!r} is a {route.kind}; suite {s.name} needs a {want[s.family]}"
                )
        unique = {}
        for sc in scenarios:
            moved = sc.on_route(args.route)
            unique.setdefault(moved.name, moved)
        scenarios = list(unique.values())
    if args.episode_length is not None:
        from .envs.config import CarPlatoonConfig

        try:
            CarPlatoonConfig(episode_length_s=args.episode_length)
        except ParameterError as e:
            parser.error(f"argument --episode-length: {e}")
    if args.dt is not None:
        from .envs.config import CarPlatoonConfig

        if args.dt not in ("paper", "training"):
            try:
                args.dt = float(args.dt)
            except ValueError:
                parser.error(f"argument --dt: {args.dt!r} is not a step in s, paper or training")
        try:
            CarPlatoonConfig(dt_s=args.dt)
        except ParameterError as e:
            parser.error(f"argument --dt: {e}")
    rows, skipped = evaluate(
        scenarios, entries, args.episodes, episode_length_s=args.episode_length, dt_s=args.dt, progress=not args.quiet
    )
    meta = {
        "suites": ", ".join(args.suite),
        "suite_versions": {s.name: s.version for s in suites},
        "split": args.split,
        "route": args.route,
        "episodes": args.episodes,
        "episode_length_s": args.episode_length,
        "dt_s": args.dt,
        "policies": [e.__dict__ for e in entries],
    }
    out = write_outputs(Path(args.out), rows, skipped, meta, reps=args.bootstrap_reps, figures=not args.no_figures)
    print(out["markdown"].read_text())
    print(
        f"wrote {out['results_json']}, {out['results_csv']}, {out['markdown']}"
        + (f" and {len(out['figures'])} figure(s)" if out["figures"] else "")
    )
    return 0


def _train(args) -> int:
    from .training import train_from_file

    over = {
        k: v
        for k, v in (
            ("out", args.out),
            ("seed", args.seed),
            ("total_timesteps", args.total_timesteps),
            ("backend", args.backend),
        )
        if v is not None
    }
    from ._validation import ParameterError

    try:
        if args.address is not None:
            from .training.config import read_toml

            raw = read_toml(args.config)
            backend = args.backend or raw.get("backend", "sb3")
            if backend != "rllib":
                raise ParameterError(
                    '--address joins a Ray cluster: it needs --backend rllib (or backend = "rllib" in the config)'
                )
            rl = raw.get("rllib", {})
            over["rllib"] = {**(rl if isinstance(rl, dict) else {}), "address": args.address}
        log = train_from_file(args.config, resume=args.resume, overrides=over, quiet=args.quiet)
    except ParameterError as e:  # a bad config or checkpoint: the message names it, no traceback
        print(f"platoon train: error: {e}", file=sys.stderr)
        return 2
    json.dump({k: v for k, v in log.items() if k != "final_evaluation"}, sys.stdout, indent=2)
    print()
    return 0


def main(argv: list[str] | None = None) -> int:
    """The ``platoon`` command. A bad input (an invalid option value or route file, an
    infeasible route, a missing file) prints one line, ``platoon: error: ...`` naming the field
    or file, and exits with status 2; ``platoon --debug ...`` shows the traceback instead."""
    from ._validation import ParameterError

    parser = _parser()
    args = parser.parse_args(argv)
    try:
        return _run(parser, args)
    except (ParameterError, OSError, json.JSONDecodeError) as e:
        if args.debug:
            raise
        print(f"platoon: error: {e}", file=sys.stderr)
        return 2


def _run(parser: argparse.ArgumentParser, args) -> int:
    if args.command == "train":
        return _train(args)
    if args.command == "evaluate":
        return _evaluate(parser, args)
    if args.parallel == "mpi":
        if args.case == "single-car":
            parser.error("--parallel applies to the car and train cases")
        from .parallel import mpi

        if mpi.is_worker():  # ranks >= 1 integrate vehicles for rank 0, which runs everything else
            mpi.serve()
            return 0
    if not args.parallel and (args.mpi_grouping != "whole" or args.mpi_exchange_every != 1):
        parser.error("--mpi-grouping and --mpi-exchange-every apply with --parallel mpi")
    if args.duration is not None and not args.duration > 0.0:
        parser.error(f"argument --duration: {args.duration:g} s must be > 0 (or left out: to the route end)")
    if not 0.0 <= args.actuator_lag <= 5.0:
        parser.error(f"argument --actuator-lag: {args.actuator_lag:g} s is outside the allowed range [0, 5] s")
    from ._validation import ParameterError
    from .dynamics.steps import resolve_step_s

    try:
        dt = args.dt if args.dt in ("paper", "training") else float(args.dt)
        args.dt = resolve_step_s("platoon simulate", "--dt", dt, "train" if args.case == "train" else "car")
    except (ValueError, ParameterError):
        parser.error(f"argument --dt: {args.dt!r} is not a step in s, paper or training")

    from pathlib import Path

    from .route import load_route
    from .simulate import simulate_car_platoon, simulate_single_car, simulate_train_platoon

    out = Path(args.out or f"runs/{args.case}")
    route = load_route(args.route) if args.route else None
    if args.case == "single-car":
        summary = simulate_single_car(
            out,
            route=route,
            duration_s=args.duration,
            seed=args.seed,
            irregularity=not args.no_irregularity,
            dt_s=args.dt,
            drive_mode=args.drive_mode,
            progress=not args.quiet,
        )
    else:
        run = simulate_car_platoon if args.case == "car" else simulate_train_platoon
        common = dict(
            topology=args.topology,
            controller=args.controller,
            route=route,
            duration_s=args.duration,
            seed=args.seed,
            dt_s=args.dt,
            control_period_s=args.control_period,
            delay_s=args.delay,
            packet_loss=args.packet_loss,
            drive_mode=args.drive_mode,
            headway_s=args.headway,
            leader_event=args.leader_event,
            leader_event_time_s=args.leader_event_time,
            supervision=None if args.no_supervision else "default",
            actuator_lag_s=args.actuator_lag,
            jerk_limit=args.jerk_limit,
        )
        if args.parallel:
            from .parallel import MPIOptions

            split = args.mpi_grouping != "whole" or args.mpi_exchange_every != 1
            common["parallel"] = MPIOptions(args.mpi_grouping, args.mpi_exchange_every) if split else args.parallel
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
