"""`uqh-gcs`: the ground-station command line.

    uqh-gcs [--connect URL] upload PLAN [--rebase] | download --out FILE [--what W] | clear [--what W]
    uqh-gcs [--connect URL] arm | disarm | mode NAME | takeoff ALT | start | land | rtl
    uqh-gcs [--connect URL] param list | param get NAME | param set NAME VALUE
    uqh-gcs [--connect URL] watch
    uqh-gcs fly [SCENARIO...] [--connect URL [--rebase]] [--out DIR] [--speed X] [--instance K] [--count N] [--watch URL]
    uqh-gcs plot DIR|flight.tlog

Exit codes (docs/contract.md §2): 0 done; 2 bad input, no vehicle or a refusal (one
line on stderr); 3 a flight that did not reach its goal; 130 Ctrl-C; 141 the reader
of our output went away.
"""
from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path

from autopilot.common.cli import EXIT_BAD_INPUT as EXIT_BAD
from autopilot.common.cli import EXIT_NOT_REACHED, EXIT_OK, OneLineParser, check_instance
from autopilot.mavlink.dialect import FORCE_ARM_MAGIC, mav
from autopilot.mavlink.items import FENCE, MISSION
from autopilot.mavlink.modes import MODE_NUMBERS
from autopilot.mavlink.links import LinkError

from .client import Gcs, GcsError, avoid_state, same_items
from .fleet import COUNT_MAX, check_count, check_watch, fly_fleet
from .formats import RALLY, FormatError, Plan, check_home, read_plan, roundest_origin, write_plan

DEFAULT_CONNECT = "udpin:127.0.0.1:14550"
EXIT_BROKEN_PIPE = 141          # 128 + SIGPIPE, as a command killed by it: the reader went away
# ArduCopter's parameters travel as INT8, INT16 or INT32 (docs/contract.md §4.4): all integers
INT_TYPES = frozenset((mav.MAV_PARAM_TYPE_UINT8, mav.MAV_PARAM_TYPE_INT8, mav.MAV_PARAM_TYPE_UINT16,
                       mav.MAV_PARAM_TYPE_INT16, mav.MAV_PARAM_TYPE_UINT32, mav.MAV_PARAM_TYPE_INT32))
PARTS = (("fence", FENCE), ("mission", MISSION), ("rally", RALLY))   # upload order: obstacles first


def avoid_label(value: int) -> str:
    """The autopilot's NAMED_VALUE_INT "avoid" (docs/contract.md): 1 a detour flown, 2 no
    path, + 4 while the safety layer limits the demand."""
    planner, safety = avoid_state(value)
    words = {1: ["AVOIDING"], 2: ["NO PATH"]}.get(planner, [])
    if safety:
        words.append("SAFETY LIMIT")
    return " ".join(words)


def fail(msg: str) -> int:
    print(f"uqh-gcs: error: {msg}", file=sys.stderr)
    return EXIT_BAD


def _gcs(args) -> Gcs:
    g = Gcs(getattr(args, "connect", None) or DEFAULT_CONNECT)
    try:
        g.connect(timeout=args.timeout)
    except BaseException:
        g.close()
        raise
    return g


def _plural(n: int, what: str) -> str:
    return f"{n} {what}" if what.endswith("s") or n == 1 else f"{n} {what}s"


def _count_line(done: list) -> str:
    names = {"mission": "mission item", "fence": "fence item", "rally": "rally point"}
    return ", ".join(_plural(n, names[k]) for k, n in done)


def cmd_upload(args):
    plan = read_plan(args.plan)
    g = _gcs(args)
    try:
        if plan.scenario is not None or args.rebase:
            plan = check_home(plan, g.origin(), args.rebase, args.plan)
        parts = {"mission": plan.mission, "fence": plan.fence, "rally": plan.rally}
        # what the file holds: a scenario is mission and fence (an empty fence clears);
        # a WPL file holds one kind; a .plan all three
        kinds = ["fence", "mission"] if plan.scenario is not None else \
            [k for k in ("fence", "mission", "rally") if k in _kinds_of(plan)]
        if "rally" in kinds and not plan.rally and not _vehicle_keeps_rally(g):
            kinds.remove("rally")              # nothing to clear on a vehicle without rally points
        todo = [(name, mt) for name, mt in PARTS if name in kinds]
        # each part is replaced atomically by the vehicle; so that the file as a whole is
        # too, what a later refusal would leave half-replaced is put back
        before = {name: g.download(mt) for name, mt in todo[:-1]} if len(todo) > 1 else {}
        done = []
        for name, mt in todo:
            items = parts[name]
            try:
                g.upload(items, mt)
                if not same_items(items, g.download(mt)):
                    raise GcsError(f"the {name} read back differs from the one uploaded")
            except GcsError as e:
                text = str(e) if str(e).startswith(("mission", "fence", "rally")) else f"{name}: {e}"
                unsure = getattr(e, "unsure", False)
                if unsure:
                    text += f" (the vehicle may hold the new {name}: every item was sent, its final ACK never came)"
                if unsure and done:            # a new mission with the old fence would be the worse mix
                    raise GcsError(f"{text}; the new {' and '.join(n for n, _, _ in done)} kept") from None
                raise GcsError(text + _restore(g, done, before)) from None
            done.append((name, mt, max(len(items) - 1, 0) if name == "mission" else len(items)))
    finally:
        g.close()
    print(f"uploaded and verified: {_count_line([(n, k) for n, _, k in done])}")
    return EXIT_OK


def _restore(g: Gcs, done, before) -> str:
    """Put back the parts already replaced -> what to add to the error line."""
    if not done:
        return ""
    back, lost = [], []
    for name, mt, _ in done:
        try:
            g.upload(before[name], mt)
            back.append(name)
        except GcsError:
            lost.append(name)
    text = f"; the previous {' and '.join(back)} put back" if back else ""
    if lost:
        text += f"; the new {' and '.join(lost)} could not be taken back (the link?)"
    return text


def _vehicle_keeps_rally(g: Gcs) -> bool:
    """AUTOPILOT_VERSION's MISSION_RALLY capability bit."""
    v = g.latest.get("AUTOPILOT_VERSION") or g.request(mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, "AUTOPILOT_VERSION")
    return bool(v is not None and v.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)


def _kinds_of(plan: Plan) -> set:
    """The parts a .plan or WPL file describes (a WPL file one kind; a .plan all)."""
    if plan.kind == "plan":
        return {"mission", "fence", "rally"}
    if plan.fence:
        return {"fence"}
    if plan.rally:
        return {"rally"}
    return {"mission"}


def cmd_download(args):
    ext = Path(args.out).suffix.lower()
    if ext not in (".plan", ".waypoints", ".txt", ".wpl", ".fence", ".rally", ".yaml", ".yml"):
        return fail(f"{args.out}: unknown format {ext or '(no extension)'}: use .plan, .waypoints or .txt (WPL), "
                    f"or .yaml (a scenario)")
    kinds = [k for k in ("mission", "fence", "rally") if args.what in (k, "all")]
    g = _gcs(args)
    got = {"mission": [], "fence": [], "rally": []}
    try:
        for name, mt in PARTS:
            if name not in kinds:
                continue
            try:
                got[name] = g.download(mt)
            except GcsError as e:
                if name == "rally" and args.what == "all" and "UNSUPPORTED" in str(e):
                    continue                   # a vehicle without rally points
                raise GcsError(f"{name}: {e}") from None
        origin = g.origin()
        home = g.latest.get("HOME_POSITION")
    finally:
        g.close()
    mission = got["mission"]
    if origin is not None:
        positions = mission[1:] + got["fence"] + got["rally"]
        origin = roundest_origin(getattr(g, "origin_choices", [origin]), positions)
        start = (home.y, home.x) if home is not None else None     # the vehicle's home, ENU
    else:
        origin = (mission[0].lat, mission[0].lon, mission[0].z) if mission else (0.0, 0.0, 0.0)
        start = None
    plan = Plan(mission, got["fence"], origin, rally=got["rally"], start=start)
    written = write_plan(plan, args.out, what=args.what)
    names = {"mission": "mission item", "fence": "fence item", "rally": "rally point"}
    print("downloaded " + ", ".join(f"{_plural(n, names[k])} -> {f}" for k, n, f in written))
    return EXIT_OK


def cmd_clear(args):
    g = _gcs(args)
    cleared = []
    try:
        for what, mt in PARTS:
            if args.what in (what, "all"):
                try:
                    g.clear(mt)
                except GcsError as e:
                    if what == "rally" and args.what == "all" and "UNSUPPORTED" in str(e):
                        continue
                    raise
                cleared.append(what)
    finally:
        g.close()
    print(f"cleared: {', '.join(cleared)}")
    return EXIT_OK


def _simple(args, action):
    g = _gcs(args)
    try:
        action(g)
    finally:
        g.close()
    return EXIT_OK


def cmd_arm(args):
    return _simple(args, lambda g: (g.check(mav.MAV_CMD_COMPONENT_ARM_DISARM, "arming", 1), print("armed")))


def cmd_disarm(args):
    return _simple(args, lambda g: (g.check(mav.MAV_CMD_COMPONENT_ARM_DISARM, "disarming", 0,
                                            FORCE_ARM_MAGIC if args.force else 0), print("disarmed")))


def cmd_mode(args):
    if args.name.upper() not in MODE_NUMBERS:
        return fail(f"unknown mode {args.name!r} (one of {', '.join(MODE_NUMBERS)})")
    return _simple(args, lambda g: (g.set_mode(args.name), print(f"mode {args.name.upper()}")))


def cmd_takeoff(args):
    if not (math.isfinite(args.alt) and 0 < args.alt <= 500):
        return fail(f"takeoff altitude {args.alt}: expected 0 < ALT <= 500 m")
    return _simple(args, lambda g: (g.check(mav.MAV_CMD_NAV_TAKEOFF, "take-off", 0, 0, 0, 0, 0, 0, args.alt),
                                    print(f"taking off to {args.alt:g} m")))


def cmd_start(args):
    return _simple(args, lambda g: (g.check(mav.MAV_CMD_MISSION_START, "mission start"), print("mission started")))


def cmd_land(args):
    return _simple(args, lambda g: (g.check(mav.MAV_CMD_NAV_LAND, "land"), print("landing")))


def cmd_rtl(args):
    return _simple(args, lambda g: (g.check(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, "return to launch"),
                                    print("returning to launch")))


def cmd_param(args):
    if args.op != "list" and not args.name:
        return fail(f"param {args.op}: NAME missing")
    if args.op == "set":
        if args.value is None:
            return fail(f"param set {args.name.upper()}: VALUE missing")
        try:
            value = float(args.value)
        except ValueError:
            return fail(f"param set {args.name.upper()}: {args.value!r} is not a number")
        if not math.isfinite(value):
            return fail(f"param set {args.name.upper()}: {args.value!r} is not a finite number")
    g = _gcs(args)
    try:
        if args.op == "list":
            ps = g.params()
            g.close()
            for name in sorted(ps):
                v, t = ps[name]
                print(f"{name:16s} {int(v) if t in INT_TYPES else v:g}")
            return EXIT_OK
        name = args.name.upper()
        ps = g.params()
        if name not in ps:
            close = [n for n in sorted(ps) if n.split("_")[0] == name.split("_")[0]][:8]
            return fail(f"parameter {name} does not exist" + (f" (did you mean {', '.join(close)}?)" if close else ""))
        got, ptype = ps[name]
        if args.op == "get":
            print(f"{name} {int(got) if ptype in INT_TYPES else got:g}")
            return EXIT_OK
        kept = g.param_set(name, value)
        want = math.floor(value + 0.5) if ptype in INT_TYPES else value   # the vehicle rounds half up
        if abs(kept - want) > 1e-6 * max(1.0, abs(want)):
            why = g.last_param_texts[-1] if g.last_param_texts else "out of range or not allowed"
            return fail(f"parameter {name}: {value:g} refused by the vehicle ({why}); it kept {kept:g}")
        if ptype in INT_TYPES and want != value:
            return fail(f"parameter {name} is an integer: {value:g} is not one (the vehicle kept {kept:g})")
        print(f"{name} {int(kept) if ptype in INT_TYPES else kept:g}")
        return EXIT_OK
    finally:
        g.close()


def cmd_watch(args):
    g = _gcs(args)
    end = time.monotonic() + args.duration if args.duration else math.inf
    try:
        last = 0.0
        while time.monotonic() < end:
            g.pump(0.1)
            now = time.monotonic()
            if now - last < 0.5:
                continue
            last = now
            lp = g.latest.get("LOCAL_POSITION_NED")
            nav = g.latest.get("NAV_CONTROLLER_OUTPUT")
            cur = g.latest.get("MISSION_CURRENT")
            pos = f"E {lp.y:7.1f} N {lp.x:7.1f} up {-lp.z:5.1f} m  {math.hypot(lp.vx, lp.vy):4.1f} m/s" if lp else "no position"
            xt = f"xtrack {nav.xtrack_error:6.2f} m" if nav else ""
            av = g.latest.get("NAMED_VALUE_INT")
            avoid = avoid_label(av.value) if av is not None and av.name.rstrip("\0") == "avoid" else ""
            wp = f"wp {cur.seq}" if cur else ""
            print(f"{g.mode_name():9s} {'ARMED' if g.armed() else 'disarmed':8s} {pos}  {xt}  {wp}  {avoid}", flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        g.close()
    return EXIT_OK


def cmd_fly(args):
    from .fly import fly
    from uqh_sitl.api import ScenarioError, load_scenario
    names = args.scenario or ["paper-1"]
    try:
        scns = [load_scenario(n) for n in names]
    except ScenarioError as e:
        return fail(str(e))
    scn = scns[0]
    plan = read_plan(scn.source)
    if args.speed != "max":
        try:
            if not (math.isfinite(float(args.speed)) and float(args.speed) > 0):
                raise ValueError
        except ValueError:
            return fail(f"--speed {args.speed!r}: expected a positive number or 'max'")
    connect = getattr(args, "connect", None)
    if args.rebase and connect is None:
        return fail("--rebase needs --connect: a flight started here uses the scenario's own home")
    instance = getattr(args, "instance", None)
    if instance is not None:
        if connect is not None:
            return fail("--instance and --connect: give one (--instance starts the vehicle)")
        try:
            check_instance(instance)
        except ValueError as e:
            return fail(str(e))
    out = Path(args.out)
    count = args.count
    if len(names) > 1:              # one scenario per vehicle: the list is the fleet
        if count is not None and count != len(names):
            return fail(f"{len(names)} scenarios and --count {count}: give one scenario for every vehicle "
                        f"(--count {len(names)}, or no --count), or one scenario for all")
        count = len(names)
    if count is not None:
        if connect is not None:
            return fail("--count and --connect: give one (--count starts its vehicles)"
                        if args.count is not None else "several scenarios and --connect: --connect flies one")
        try:
            check_count(count, instance or 0)
        except ValueError as e:
            return fail(str(e))
    if args.watch is not None:
        if count is None or count < 2:
            return fail(f"--watch {args.watch}: for a fleet (--count N or several scenarios); one vehicle's "
                        f"watcher port is 14540 + 10 N already")
        try:
            check_watch(args.watch, instance or 0, count)
        except ValueError as e:
            return fail(str(e))
    if count is not None and count > 1:
        return fly_fleet(names if len(names) > 1 else names[0], out, count, instance or 0, args.speed, args.seed,
                         watch=args.watch)
    watch_link = getattr(args, "watch_link", None)
    summary = fly(plan, out, speed=args.speed, seed=args.seed, connect=connect,
                  connect_timeout=args.timeout if connect else 30.0, scenario_path=scn.source,
                  rebase=args.rebase, instance=instance, lockstep_core=args.lockstep_core,
                  watch=watch_link if instance is not None else None,
                  world=(getattr(args, "world_link", None), getattr(args, "world_group", "")))
    print(f"{plan.scenario.name}: {summary['outcome']} | flight {summary['flight_time_s']} s | "
          f"clearance {summary['min_clearance_m']} m | xtrack rms {summary['xtrack_rms_m']} m | "
          f"last 50 m {summary['xtrack_rms_last50_m']} m | sim {summary['sim_time_s']} s in "
          f"{summary['wall_time_s']} s -> {out}")
    return EXIT_OK if summary["outcome"] == "goal_reached" else EXIT_NOT_REACHED


def cmd_plot(args):
    from .plot import plot
    written = plot(Path(args.source), Path(args.out) if args.out else None)
    print("wrote " + ", ".join(str(p) for p in written))
    return EXIT_OK


def build_parser():
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--connect", default=argparse.SUPPRESS, metavar="URL",
                        help=f"vehicle link (default {DEFAULT_CONNECT})")
    common.add_argument("--timeout", type=float, default=argparse.SUPPRESS,
                        help="seconds to wait for the vehicle (default 5)")
    ap = OneLineParser(prog="uqh-gcs", description="uqh ground station", parents=[common])
    sub = ap.add_subparsers(dest="command", parser_class=OneLineParser, required=True)

    def add(name, func, help_):
        p = sub.add_parser(name, help=help_, parents=[common])
        p.set_defaults(func=func)
        return p
    p = add("upload", cmd_upload, "upload a scenario YAML, QGC .plan or WPL file (mission, fence, rally), then verify")
    p.add_argument("plan")
    p.add_argument("--rebase", action="store_true",
                   help="a scenario whose home is not the vehicle's: move it there (ENU offsets kept)")
    p = add("download", cmd_download, "download mission, fence and rally points to a .plan, .waypoints/.txt (WPL) "
                                      "or .yaml file")
    p.add_argument("--out", required=True)
    p.add_argument("--what", choices=["mission", "fence", "rally", "all"], default="all",
                   help="what to write (all: a WPL mission file gets NAME.fence.EXT and NAME.rally.EXT beside it)")
    p = add("clear", cmd_clear, "clear the mission, the fence and/or the rally points")
    p.add_argument("--what", choices=["mission", "fence", "rally", "all"], default="all")
    add("arm", cmd_arm, "arm the motors")
    p = add("disarm", cmd_disarm, "disarm the motors")
    p.add_argument("--force", action="store_true", help="also in flight")
    p = add("mode", cmd_mode, f"set the flight mode ({', '.join(MODE_NUMBERS)})")
    p.add_argument("name")
    p = add("takeoff", cmd_takeoff, "take off (GUIDED, armed) to ALT metres")
    p.add_argument("alt", type=float)
    add("start", cmd_start, "start the mission")
    add("land", cmd_land, "land here")
    add("rtl", cmd_rtl, "return to launch")
    p = add("param", cmd_param, "list, get or set parameters")
    p.add_argument("op", choices=["list", "get", "set"])
    p.add_argument("name", nargs="?")
    p.add_argument("value", nargs="?")
    p = add("watch", cmd_watch, "live telemetry")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p = add("fly", cmd_fly, "start the SITL (unless --connect), fly a scenario, write the report folder "
                            "(--count N: N vehicles at once, a folder each)")
    p.add_argument("scenario", nargs="*", help="scenario YAML or bundled name (default paper-1); several: "
                   "a fleet, vehicle i on the i-th")
    p.add_argument("--out", default="report", help="report folder (default ./report)")
    p.add_argument("--speed", default="max", help="real-time factor or 'max' (default max)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rebase", action="store_true",
                   help="with --connect: fly the scenario about the vehicle's home (ENU offsets kept)")
    p.add_argument("--instance", type=int, metavar="N",
                   help="start the vehicle as instance N (SITL -I N: sim 4560 + 10 N, this ground station on "
                   "14550 + 10 N, 14540 + 10 N free for MAVProxy or QGC to watch, system N + 1); default: free ports")
    p.add_argument("--count", type=int, metavar="N",
                   help=f"fly N vehicles at once (1..{COUNT_MAX}): instances K..K + N - 1 (K: --instance, default "
                   "0), each its own simulator and autopilot, its report in OUT/vehicle-1..N, a line each, "
                   "the worst one's exit code; 1: as without --count")
    p.add_argument("--watch", metavar="URL",
                   help="a fleet: every vehicle's second link to URL (udpout: or tcp:; default "
                   "udpout:127.0.0.1:14540 + 10 K), one watcher (MAVProxy, QGC) sees them all by system id")
    p.add_argument("--lockstep-core", type=int, help=argparse.SUPPRESS)   # set by --count for each vehicle
    p.add_argument("--watch-link", help=argparse.SUPPRESS)               # set by --count for each vehicle
    p.add_argument("--world-link", help=argparse.SUPPRESS)               # set by --count: the world hub
    p.add_argument("--world-group", default="", help=argparse.SUPPRESS)  # set by --count: copies' group
    p = add("plot", cmd_plot, "Fig. 6/7 pictures from a report folder or a flight.tlog")
    p.add_argument("source")
    p.add_argument("--out", help="folder for the pictures (default: next to the source)")
    return ap


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP (a `kill`, `timeout`, a closed terminal): taken as Ctrl-C is, so
    `fly` stops its children and removes its temporary folder on every way out."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _terminate(signum, _frame):
    for sig in (signal.SIGTERM, signal.SIGHUP):     # once: a second one must not cut the clean-up short
        signal.signal(sig, signal.SIG_IGN)
    raise Terminated(signum)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if not hasattr(args, "timeout"):
        args.timeout = 5.0
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, _terminate)
    try:
        rc = args.func(args)
        sys.stdout.flush()          # here, not at exit: a closed pipe must end quietly too
        return rc
    except BrokenPipeError:
        return _broken_pipe()
    except (GcsError, FormatError, LinkError, OSError) as e:
        return fail(str(e))
    except KeyboardInterrupt as e:
        signum = getattr(e, "signum", signal.SIGINT)
        print(f"uqh-gcs: {'interrupted' if signum == signal.SIGINT else 'terminated'} "
              f"({signal.Signals(signum).name})", file=sys.stderr)
        return 128 + signum          # the shell's convention: 130 Ctrl-C, 143 SIGTERM, 129 SIGHUP


def _broken_pipe() -> int:
    """The reader of our output went away (`uqh-gcs param list | head -2`): stop quietly,
    as a command killed by SIGPIPE would, with nothing left for Python to flush at exit."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    return EXIT_BROKEN_PIPE


if __name__ == "__main__":
    sys.exit(main())
