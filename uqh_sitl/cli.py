"""`uqh-sitl`: the simulator process, and `uqh-sitl run SCENARIO` (one process, full speed)."""
from __future__ import annotations

import argparse
import sys
import time

import yaml

from autopilot.common.cli import EXIT_BAD_INPUT, EXIT_OK, OneLineParser, Outcome



EXIT_CODES = ("exit codes: 0 goal_reached (final waypoint reached and landed); 3 no_path, collision, crash, "
              "timeout (the report folder is still written); 2 bad input; 130 interrupted")


def fail(msg: str) -> int:
    print(f"uqh-sitl: error: {msg}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _parse_params(pairs):
    out = {}
    for kv in pairs or []:
        if "=" not in kv:
            raise ValueError(f"--param {kv!r}: expected NAME=VALUE")
        k, v = kv.split("=", 1)
        out[k.strip().upper()] = v.strip()
    return out


def cmd_run(args) -> int:
    from .evaluation.report import write_report
    from .runner.run import make_params, run_scenario
    from .scenarios.scenario import load_scenario

    t_start = time.perf_counter()
    try:
        scn = load_scenario(args.scenario)
        params = make_params(args.params, _parse_params(args.param), args.law)
    except (ValueError, OSError) as e:
        return fail(str(e))
    except yaml.YAMLError:
        return fail(f"{args.params}: not valid YAML")
    res = run_scenario(scn, seed=args.seed, params=params)
    summary = write_report(res, args.out, plots=not args.no_plots)
    total = time.perf_counter() - t_start
    rtf = res.sim_time_s / res.wall_time_s if res.wall_time_s > 0 else float("inf")
    print(f"{scn.name}: {summary['outcome']} | flight {summary['flight_time_s']} s | "
          f"clearance {summary['min_clearance_m']} m | xtrack rms {summary['xtrack_rms_m']} m | "
          f"sim {res.sim_time_s:.1f} s in {res.wall_time_s:.2f} s ({rtf:.0f}x real time; "
          f"whole command {total:.1f} s) -> {args.out}")
    return Outcome(summary["outcome"]).exit_code


def build_parser() -> argparse.ArgumentParser:
    ap = OneLineParser(prog="uqh-sitl", description="uqh quadrotor simulator")
    sub = ap.add_subparsers(dest="command", parser_class=OneLineParser)
    r = sub.add_parser("run", help="simulate a scenario in one process at full speed and write the report folder",
                       epilog=EXIT_CODES)
    r.add_argument("scenario", help="scenario YAML file, or a bundled name (paper-1, paper-2, ...)")
    r.add_argument("--out", default="report", help="report folder (default: ./report)")
    r.add_argument("--seed", type=int, default=0, help="noise and gust seed (default 0)")
    r.add_argument("--law", choices=["paper", "proportional", "l1"], help="guidance law (parameter GD_LAW)")
    r.add_argument("--params", help="autopilot parameter YAML (NAME: value)")
    r.add_argument("--param", action="append", metavar="NAME=VALUE", help="set one parameter (repeatable)")
    r.add_argument("--no-plots", action="store_true", help="skip path.png and xtrack.png")
    r.set_defaults(func=cmd_run)
    from .campaign.cli import add_parser as add_campaign_parser
    add_campaign_parser(sub)
    return ap


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["world"]:       # the hub of a world shared by several simulators
        from .runner.worldhub import main as world_main
        return world_main(argv[1:])
    if not argv or argv[0] not in ("run", "campaign"):
        # without the `run` sub-command this is the simulator process
        if argv[:1] in (["-h"], ["--help"]):
            build_parser().print_help()
            print("\nwithout a sub-command: the simulator process; uqh-sitl --help-process for its flags")
            print("uqh-sitl world --vehicles N: the hub of one world shared by N simulators (--world HOST:PORT)")
            return EXIT_OK
        from .runner.process import main as sim_main
        return sim_main([a for a in argv if a != "--help-process"] + (["--help"] if "--help-process" in argv else []))
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
