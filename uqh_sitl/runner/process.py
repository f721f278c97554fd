"""`uqh-sitl`: the simulator process (plant, sensors, battery, wind, world truth) in
lockstep with the autopilot over UDP 4560 (docs/contract.md §3).

Step k: send the sensors of t_k, wait for the HIL_ACTUATOR_CONTROLS answering t_k,
integrate to t_k+1. A step that is not answered is re-sent after a few round trips
(adaptive), so a lost datagram costs about a millisecond, and the simulator still
waits, holding the vehicle's state, for an autopilot that starts late or restarts. Only
the autopilot it is bound to is heard. At --speed max (without --cpu) it pins itself to
the core the autopilot picks too (simlink.lockstep_core): the lockstep hands over
within one core far faster than across cores.

With --world HOST:PORT the vehicle flies in one world with other simulators' vehicles
(a `uqh-sitl world` hub, runner/worldhub.py; docs/contract.md §2 "One world"): every
step's position goes to the hub, and before integrating from step k the simulator asks
it about k (Simulator._world_step): a contact with another vehicle is a crash there.
"""
from __future__ import annotations

import math
import os
import re
import select
import socket
import sys
import time

from autopilot.common.cli import (EXIT_BAD_INPUT, EXIT_NOT_REACHED, EXIT_OK, OneLineParser, check_instance, sim_port,
                                  stop_on_signals)
from autopilot.mavlink.dialect import mav
from autopilot.mavlink.simlink import ARMED, ID_ACT, FastCodec, PackCounter, lockstep_core
from autopilot.mavlink.links import LinkError, UdpLink
from autopilot.mavlink.proximity import encode

from ..model.plant import Impact, Plant, tilt_rad
from ..model.vehicle import load_vehicle
from ..scenarios.scenario import DEFAULT_HOME, ScenarioError, load_scenario
from ..world.obstacles import World
from ..world.rangefinder import Rangefinder, senses
from ..world.sensors import Wind
from .simstep import SimSensors, exchange_period_us
from .worldlink import WorldClosed, WorldLink

# the truth log (--log): one row per logged exchange step, ENU and SI units, the four motor
# commands (0..1) and 1 while the body touches an obstacle (uqh_sitl.api.read_truth_log)
TRUTH_COLUMNS = ("t", "x_east", "y_north", "z_up", "vx", "vy", "vz", "roll", "pitch", "yaw",
                 "motor1", "motor2", "motor3", "motor4", "collided")
SIM_SYSID = 200        # the simulator's own system id (not the vehicle's)
RESEND_S = 0.2         # re-send period before the autopilot first answers, or once it is silent ...
GONE_S = 1.0           # ... for this long
HOLD_S = 0.05          # re-send period of step 0 while --wait-armed holds it
RTO_MIN_S = 0.001      # the shortest re-send timeout
RTO_RTTS = 4.0         # re-send after this many smoothed round trips ...
RTO_PERIODS = 3.0      # ... but at most this many exchange periods of wall time (paced runs)
RTO_GROWTH = 1.5       # each further re-send of a step waits this much longer (loss is random,
RTO_LOSSY_S = 0.02     # not congestion: doubling would make > 50 % loss crawl), up to this
OFF_PWM = (0.0, 0.0, 0.0, 0.0)


def _floats(text, n, what):
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"{what}: expected {n} comma-separated numbers, got {text!r}")
    return vals


def _positive(text, what, lo_open=True, hi=math.inf):
    v = _floats(text, 1, what)[0]
    if v < 0 or (lo_open and v == 0) or v > hi:
        raise ValueError(f"{what}: {v:g} is out of range ({'>' if lo_open else '>='} 0{'' if hi == math.inf else f', <= {hi:g}'})")
    return v


def build_parser():
    ap = OneLineParser(prog="uqh-sitl", description="uqh simulator process (see also: uqh-sitl run)")
    ap.add_argument("--autopilot", help="autopilot link (default udpout:127.0.0.1:4560, + 10 N with --instance N)")
    ap.add_argument("--instance", type=int, metavar="N",
                    help="vehicle N of several on one machine, as SITL's -I N: the default autopilot link's port "
                    "4560 + 10 N (0..254; default 0)")
    ap.add_argument("--home", help="LAT,LON,ALT of the origin (default 48.6656,6.1557,200 or the scenario's)")
    ap.add_argument("--start", help="X,Y spawn point, ENU m (default the scenario's, or 0,0)")
    ap.add_argument("--scenario", help="scenario YAML: world (obstacles), wind, noise, start, home, battery, faults")
    ap.add_argument("--speed", default="1", help="real-time factor, or 'max' (default 1)")
    ap.add_argument("--seed", type=int, default=0, help="noise and gust seed")
    ap.add_argument("--log", help="truth CSV, one row per exchange step")
    ap.add_argument("--wait-armed", action="store_true",
                    help="hold at t=0 until the autopilot is armed (deterministic runs)")
    ap.add_argument("--cpu", type=int, help="pin to this CPU core (see uqh-autopilot --cpu); without it, "
                    "--speed max picks the autopilot's core itself (UQH_AUTOPIN=0: no)")
    ap.add_argument("--log-hz", default="50", help="truth log rate (default 50 Hz)")
    ap.add_argument("--physics-hz", default="1000", help="RK4 step rate (default 1000 Hz)")
    ap.add_argument("--exchange-hz", default="250",
                    help="lockstep exchange rate; 1e6/rate must be whole microseconds (default 250 Hz)")
    ap.add_argument("--battery-pct", help="battery state of charge at start, %% (default the scenario's, 100)")
    ap.add_argument("--battery-drain", help="drain the battery this many times faster than the current draws "
                    "it (default the scenario's, 1)")
    ap.add_argument("--position-lost-at", help="sim time (s) at which LOCAL_POSITION_NED stops "
                    "(attitude and IMU go on; default the scenario's faults.position_lost_at)")
    ap.add_argument("--position-lost-for", help="and comes back after this many seconds (default never)")
    ap.add_argument("--world", metavar="HOST:PORT",
                    help="fly in the world of a `uqh-sitl world` hub there (several vehicles in one world: each "
                    "one's contact with the others, at equal sim time; give each simulator its --instance)")
    ap.add_argument("--world-group", default="", metavar="NAME",
                    help="with --world: the vehicles of one group are copies of one flight, not checked against "
                    "each other (default: none)")
    ap.add_argument("--motors-off-at", help="sim time (s) from which the rotors get no command (a crash test; "
                    "default the scenario's faults.motors_off_at)")
    return ap


class Simulator:
    def __init__(self, args):
        n = check_instance(getattr(args, "instance", None))
        if getattr(args, "autopilot", None) is None:
            args.autopilot = f"udpout:127.0.0.1:{sim_port(n)}"
        scn = load_scenario(args.scenario) if args.scenario else None
        home = _floats(args.home, 3, "--home") if args.home else (scn.home if scn else DEFAULT_HOME)
        start = _floats(args.start, 2, "--start") if args.start else (scn.start if scn else (0.0, 0.0))
        if args.speed == "max":
            self.speed = math.inf
        else:
            self.speed = _positive(args.speed, "--speed")
        physics_hz = _positive(args.physics_hz, "--physics-hz", hi=1e6)
        exchange_hz = _positive(args.exchange_hz, "--exchange-hz", hi=1e6)
        log_hz = _positive(args.log_hz, "--log-hz", hi=1e6)
        self.dt_us = exchange_period_us(exchange_hz)
        over = {}
        if args.battery_pct is not None:
            over["charge_pct"] = _positive(args.battery_pct, "--battery-pct", hi=100.0)
        if args.battery_drain is not None:
            over["drain"] = _positive(args.battery_drain, "--battery-drain", hi=10000.0)
        if args.position_lost_at is not None:
            over["position_lost_at"] = _positive(args.position_lost_at, "--position-lost-at", lo_open=False)
        if args.position_lost_for is not None:
            if args.position_lost_at is None and (scn is None or scn.position_lost_at is None):
                raise ValueError("--position-lost-for: needs --position-lost-at")
            over["position_lost_for"] = _positive(args.position_lost_for, "--position-lost-for")
        motors_off = scn.motors_off_at if scn else None
        if args.motors_off_at is not None:
            motors_off = _positive(args.motors_off_at, "--motors-off-at", lo_open=False)
        # the first step integrated with the rotors off (none: never)
        self.k_off = math.inf if motors_off is None else math.ceil(motors_off * exchange_hz - 1e-9)
        self.vehicle = load_vehicle()
        heading = math.radians(scn.start_heading_deg) if scn else 0.0
        self.plant = Plant(self.vehicle, physics_hz, x=start[0], y=start[1], z=0.0, psi=heading)
        if scn is not None:
            self.sim = SimSensors.for_scenario(scn, self.vehicle, self.dt_us, args.seed, home_alt_m=home[2], **over)
        else:
            self.sim = SimSensors(self.vehicle, self.dt_us, seed=args.seed, home_alt_m=home[2], **over)
        self.wind = Wind(scn.wind_mean, scn.gust_std, scn.gust_tau, args.seed) if scn else Wind()
        self.world = World(scn.obstacles if scn else [], self.vehicle.L_m, motion=scn.motion if scn else None)
        # the rangefinder (OBSTACLE_DISTANCE with the sensor steps) when the world holds
        # an obstacle the autopilot is not told about
        self.rangefinder = Rangefinder.for_vehicle(self.vehicle, scn.obstacles, args.seed, scn.motion) \
            if scn is not None and senses(scn) else None
        self.home = home
        self.worldlink = None
        if getattr(args, "world", None):
            self.worldlink = WorldLink(args.world, n + 1, self.dt_us, self.vehicle.L_m, home,
                                       args.world_group, (start[0], start[1], 0.0))
        self.world_error = None   # why the shared world ended the run
        self.link = UdpLink(args.autopilot, SIM_SYSID, 1)
        self.sock = self.link.sock
        # the autopilot: the udpout address, or (udpin) the first that writes to us
        self.peer = self.link.peers[0] if self.link.kind == "udpout" else None
        self.codec = FastCodec(SIM_SYSID, 1)
        self.wait_armed = args.wait_armed
        self.log = open(args.log, "w", buffering=1 << 16) if args.log else None
        self.log_every = max(1, int(round(exchange_hz / log_hz)))
        if self.log:
            self.log.write(",".join(TRUTH_COLUMNS) + "\n")
        self.running = True
        self.collided = False
        self.crash = None         # the crash that ended the run (plant.Impact)
        # lockstep statistics
        self.srtt = None
        self.stats = {"steps": 0, "resends": 0, "strangers": 0, "stale_answers": 0}
        # the port of the link's listening end: both ends pick their core from it
        self.link_port = self.link.peers[0][1] if self.link.kind == "udpout" else self.link.port

    def autopin(self) -> int | None:
        """At --speed max without --cpu: pin to the core the autopilot will pick too
        (simlink.lockstep_core); a hand-over within one core is far cheaper than across
        cores. -> the core, or None."""
        if self.speed != math.inf:
            return None
        core = lockstep_core(self.link_port, os.sched_getaffinity(0))
        if core is not None:
            os.sched_setaffinity(0, {core})
        return core

    # -- datagrams -----------------------------------------------------------------------
    def _sensor_datagram(self, k):
        out = b"".join([self.codec.frame(i, *f) for i, f in self.sim.step(self.plant, k)])
        rf = self.rangefinder
        if rf is not None and rf.due(k * self.dt_us):
            s = self.plant.s
            out += self.link.pack(encode(rf.message_fields(k * self.dt_us, s[0], s[1], s[8])))
        return out

    def _extras(self):
        lat, lon, alt = self.home
        return (self.link.pack(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GENERIC, mav.MAV_AUTOPILOT_INVALID,
                                                             0, 0, mav.MAV_STATE_ACTIVE, 3)) +
                self.link.pack(mav.MAVLink_gps_global_origin_message(int(round(lat * 1e7)), int(round(lon * 1e7)),
                                                                     int(round(alt * 1000)), 0)))

    def _send(self, data: bytes) -> None:
        if self.peer is None:
            return
        try:
            self.sock.sendto(data, self.peer)
        except OSError:       # e.g. the autopilot's port is closed (ICMP): re-sent later
            pass

    def _answer(self, data: bytes, addr, t_us: int):
        """The HIL_ACTUATOR_CONTROLS fields answering t_us in this datagram, or None."""
        if self.peer is None:
            self.peer = addr
        elif addr != self.peer:
            self.stats["strangers"] += 1
            return None
        ans = None
        for msgid, f in FastCodec.split(data)[0]:
            if msgid == ID_ACT:
                if f[0] == t_us:
                    ans = f       # (time_usec, flags, 16 controls, mode)
                else:
                    self.stats["stale_answers"] += 1
        return ans

    def _wait(self, t_us: int, deadline: float):
        """The answer to t_us, or None at the deadline (monotonic s)."""
        sock = self.sock
        while True:
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                wait = deadline - time.monotonic()
                if wait <= 0.0 or not self.running:
                    return None
                try:
                    select.select([sock], [], [], wait)
                except InterruptedError:
                    pass
                continue
            except OSError:                      # ICMP port unreachable: nobody there yet
                if time.monotonic() >= deadline:
                    return None
                continue
            ans = self._answer(data, addr, t_us)
            if ans is not None:
                return ans

    def _rto(self) -> float:
        if self.srtt is None:
            return RESEND_S
        rto = max(RTO_MIN_S, RTO_RTTS * self.srtt)
        if self.speed != math.inf:
            rto = min(rto, max(RTO_MIN_S, RTO_PERIODS * self.dt_us / 1e6 / self.speed))
        return min(rto, RESEND_S)

    # -- the lockstep ------------------------------------------------------------------------
    def run(self):
        k = 0
        dgram = self._sensor_datagram(0)
        self._send(self._extras() + dgram)
        sent = last_extra = time.monotonic()
        rto = RESEND_S
        wall0 = None
        s = self.plant.s
        dt = self.dt_us / 1e6
        answered = holding = resent = False
        last_answer = sent
        while self.running:
            t_us = k * self.dt_us
            answer = self._wait(t_us, sent + rto)
            now = time.monotonic()
            if now - last_extra >= 1.0:
                last_extra = now
                self._send(self._extras())
            if answer is None:
                if now >= sent + rto:
                    # until the first answer, every datagram carries the origin too
                    self._send((self._extras() if not answered and k == 0 else b"") + dgram)
                    self.stats["resends"] += answered and not holding
                    sent = now
                    resent = True
                    if holding:
                        rto = HOLD_S
                    elif not answered or now - last_answer > GONE_S:
                        rto = RESEND_S      # no autopilot (yet, or any more): wait for one
                    else:
                        rto = min(RTO_GROWTH * rto, max(RTO_LOSSY_S, self._rto()))
                continue
            if not resent or self.srtt is None:     # Karn: a re-sent step's answer times nothing
                rtt = now - sent
                self.srtt = rtt if self.srtt is None else 0.875 * self.srtt + 0.125 * rtt
            answered = True
            last_answer = now
            if self.wait_armed and k == 0 and not answer[18] & ARMED:
                holding, rto = True, HOLD_S       # hold step 0: re-sent every HOLD_S
                continue
            holding = False
            if self.worldlink is not None and not self._world_step(k):
                return
            pwm = answer[2:6] if k < self.k_off else OFF_PWM
            t_next = (k + 1) * dt
            self.plant.step(pwm, t_next, self.wind.step(dt))
            k += 1
            self.stats["steps"] += 1
            x, y = s[0], s[1]
            if self.worldlink is not None:
                try:
                    self.worldlink.report(k, x, y, s[2])
                except WorldClosed as e:
                    self.world_error = str(e)
                    return
            hit = self.world.collided(x, y, t_next)
            if hit and not self.collided:
                print(f"uqh-sitl: collision at t={t_next:.3f} s, ({x:.2f}, {y:.2f})", flush=True)
            self.collided |= hit
            crash = self.plant.crash
            if self.log and (k % self.log_every == 0 or crash is not None):
                self.log.write(f"{t_next:.4f},{x:.6f},{y:.6f},{s[2]:.6f},{s[3]:.6f},{s[4]:.6f},{s[5]:.6f},"
                               f"{s[6]:.6f},{s[7]:.6f},{s[8]:.6f},{pwm[0]:.6f},{pwm[1]:.6f},{pwm[2]:.6f},"
                               f"{pwm[3]:.6f},{int(hit)}\n")
            if crash is not None:
                # the ground hit faster than a landing: the flight is over (docs/contract.md §3)
                self.crash = crash
                print(crash_line(crash), flush=True)
                return
            if self.speed != math.inf:
                if wall0 is None:
                    wall0 = now - t_next / self.speed
                lag = wall0 + t_next / self.speed - time.monotonic()
                if lag > 0:
                    time.sleep(lag)
            dgram = self._sensor_datagram(k)
            self._send(dgram)
            sent = time.monotonic()
            resent = False
            rto = self._rto()

    def _world_step(self, k: int) -> bool:
        """The shared world at step k: the rangefinder sees the others (as of the hub's
        last answer); a contact is a crash at t_k (both vehicles are told the same, at
        the same step). -> False when the run ends here."""
        world = self.worldlink
        try:
            ans = world.at(k, lambda: self.running)
        except WorldClosed as e:
            self.world_error = str(e)
            return False
        if ans is None:
            return False
        s = self.plant.s
        if self.rangefinder is not None:
            self.rangefinder.others = [(b[1], b[2], b[4]) for b in world.bodies
                                       if abs(b[3] - s[2]) < b[4] + self.vehicle.L_m]
        if not ans:
            return True
        self.crash = Impact(k * self.dt_us / 1e6, float(s[0]), float(s[1]), float(s[5]), math.hypot(s[3], s[4]),
                            math.degrees(tilt_rad(s[6], s[7])), with_system=ans.touched)
        print(crash_line(self.crash), flush=True)
        return False

    def summary(self) -> str:
        st = dict(self.stats, clamped=PackCounter.clamped)
        return ", ".join(f"{k} {v}" for k, v in st.items())

    def close(self):
        if self.log:
            self.log.close()
        if self.worldlink is not None:
            self.worldlink.close()
        self.sock.close()


def crash_line(c) -> str:
    """The line a crash prints on stdout (`uqh-gcs fly` reads it back: parse_crash_line);
    a shared world's contact between vehicles ends with `: contact with system S`."""
    return (f"uqh-sitl: crash at t={c.t_s:.3f} s, ({c.x_m:.2f}, {c.y_m:.2f}): vz {c.vz_mps:.2f} m/s, "
            f"horizontal {c.vh_mps:.2f} m/s, tilt {c.tilt_deg:.1f} deg"
            + (f": contact with system {c.with_system}" if c.with_system else ""))


_CRASH_RE = re.compile(r"uqh-sitl: crash at t=(\S+) s, \((\S+), (\S+)\): vz (\S+) m/s, horizontal (\S+) m/s, "
                       r"tilt (\S+) deg(?:: contact with system (\d+))?")


def parse_crash_line(line: str):
    """crash_line's text -> plant.Impact, or None for any other line."""
    m = _CRASH_RE.match(line)
    if m is None:
        return None
    try:
        return Impact(*(float(v) for v in m.groups()[:6]), with_system=int(m.group(7) or 0))
    except ValueError:
        return None


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.cpu is not None:
            os.sched_setaffinity(0, {args.cpu})
        sim = Simulator(args)
        core = sim.autopin() if args.cpu is None else None
    except (ScenarioError, LinkError, ValueError, OSError, socket.gaierror) as e:
        print(f"uqh-sitl: error: {e}", file=sys.stderr)
        return 2

    stop_on_signals(sim)
    print(f"uqh-sitl: autopilot {args.autopilot}, speed {args.speed}"
          + (f", on core {core} (as the autopilot; --cpu or UQH_AUTOPIN=0 to choose)" if core is not None else ""),
          flush=True)
    try:
        sim.run()
    finally:
        print(f"uqh-sitl: stopped at t={sim.stats['steps'] * sim.dt_us / 1e6:.3f} s: {sim.summary()}", flush=True)
        sim.close()
    if sim.world_error:
        print(f"uqh-sitl: error: {sim.world_error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_NOT_REACHED if sim.crash is not None else EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
