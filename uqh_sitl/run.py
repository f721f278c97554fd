"""Plant and flight stack in one process, no sockets, full speed (`uqh-sitl run`).

The loop is the lockstep of docs/contract.md §3 without the transport: the flight
stack answers sensor step k, the plant integrates that answer over one exchange
period, and so on, so the result is the same as over UDP for the same seed. This is
the one place outside the autopilot that composes the whole flight stack.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from autopilot.common.cli import Outcome
from autopilot.common.events import ItemReached
from autopilot.common.frames import GeoOrigin
from autopilot.common.geometry import Leg
from autopilot.common.messages import AVOID, FlyLeg, Measurement
from autopilot.common.modes import Mode
from autopilot.flight import FlightStack
from autopilot.mavlink.items import fence_to_obstacles, mission_to_enu, obstacles_fence_items, scenario_mission_items
from autopilot.mavlink.simlink import ID_ATT, ID_LPN, StepDecoder, lpn_att_values, wire_lpn_att_values, wire_pwm, \
    wire_step
from autopilot.guidance.laws import LAW_NAMES
from autopilot.params import Params

from .plant import Plant
from .scenario import Scenario
from .sensors import Wind
from .simstep import LINK_INTERPRETED, LINK_OK, SimSensors, exchange_period_us, link_kernel
from .vehicle import VehicleParams, load_vehicle
from .world import World

@dataclass
class RunResult:
    scenario: Scenario
    rows: list                      # trajectory rows (report.COLUMNS), at log_hz
    xs: list                        # true position at every exchange step
    ys: list
    outcome: Outcome = Outcome.TIMEOUT
    reached_goal: bool = False
    collided: bool = False
    crash: object = None            # the crash (plant.Impact: where, when, how fast), or None
    touchdown: object = None        # the last touch of the ground from the air (plant.Impact), or None
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    takeoff_t: float | None = None
    landed_t: float | None = None
    move_t: float | None = None     # first horizontal motion (> 0.5 m/s)
    goal_t: float | None = None     # first time within 5 m of the goal
    events: list = field(default_factory=list)
    pred: list = field(default_factory=list)   # (t, eps_hat_ekf, eps_hat_raw) on the mission leg
    truth_eps: list = field(default_factory=list)  # (t, eps) true, at the guidance rate
    law: str = "paper"              # the guidance law flown (GD_LAW)
    margin_m: float = 5.0           # the safety radius flown (AVD_MARGIN)
    ts_s: float = 0.5               # the prediction horizon of Eq. 5 flown (GD_TS)
    wp_radius_m: float = 2.0        # the default acceptance radius flown (WPNAV_RADIUS)
    accel_mps2: float = 3.0         # the horizontal acceleration limit flown (WPNAV_ACCEL)
    angle_max_deg: float = 35.0     # the tilt limit flown (ANGLE_MAX), for the judge
    gap_m: float = 4.0              # corridors closed narrower than this (AVD_GAP), for the judge
    cpu_time_s: float = 0.0         # process CPU time of the loop (a figure a loaded machine disturbs less)
    battery: object = None          # the simulated pack at the end (uqh_sitl.battery.Battery)
    rejected_steps: int = 0         # sensor steps the flight stack refused (values out of range)
    predicted_steps: int = 0        # steps flown without a position (pos_valid False)


def make_params(path: str | None = None, overrides: dict | None = None, law: str | None = None) -> Params:
    """The autopilot's parameters for a run: a YAML file, then NAME=VALUE overrides, then
    the guidance law by name. Raises ValueError (ParamError) naming the bad one."""
    params = Params.from_yaml(path) if path else Params()
    for k, v in (overrides or {}).items():
        params.set(k, v)
    if law:
        params.set("GD_LAW", {v: k for k, v in LAW_NAMES.items()}[law])
    return params


def run_scenario(scn: Scenario, seed: int = 0, params: Params | None = None,
                 vehicle: VehicleParams | None = None, physics_hz: float = 1000.0,
                 exchange_hz: float = 250.0, log_hz: float = 50.0,
                 stop_on_no_path: bool = True, imu_every_step: bool = False) -> RunResult:
    """One flight in one process (docs/contract.md §2). imu_every_step: hand the flight
    stack the IMU at every step as the simulator port does; by default only where the
    flight uses it (the steps without a position), which is the same flight for ~10 %
    less time per step (tests/test_simlink.py checks both against the link)."""
    vehicle = vehicle or load_vehicle()
    params = params or Params()
    if scn.speed:
        params.set("WPNAV_SPEED", scn.speed * 100.0)   # cm/s (ArduCopter units)
    plant = Plant(vehicle, physics_hz, x=scn.start[0], y=scn.start[1], z=0.0,
                  psi=math.radians(scn.start_heading_deg))
    dt_us = exchange_period_us(exchange_hz)
    sim = SimSensors.for_scenario(scn, vehicle, dt_us, seed)
    wind = Wind(scn.wind_mean, scn.gust_std, scn.gust_tau, seed)
    world = World(scn.obstacles, body_radius_m=vehicle.L_m)
    # mission and fence pass through the MAVLink items, as over the link
    origin = GeoOrigin(*scn.home)
    fs = FlightStack(params, obstacles=fence_to_obstacles(obstacles_fence_items(scn.obstacles, origin), origin)[0],
                     mission=mission_to_enu(scenario_mission_items(scn, origin), origin))
    fc = fs.follower.cfg      # the settings as flown, in SI units (the stage's typed config)
    res = RunResult(scn, [], [], [], law=LAW_NAMES.get(params["GD_LAW"], "?"),
                    margin_m=fs.zones_margin_m, ts_s=fc.ts_s, wp_radius_m=fc.radius_m,
                    accel_mps2=fc.accel_mps2, angle_max_deg=params["ANGLE_MAX"] / 100.0,
                    gap_m=params["AVD_GAP"])
    dt = dt_us / 1e6
    n_max = int(round(scn.duration * exchange_hz))
    log_every = max(1, int(round(exchange_hz / log_hz)))
    goal = scn.goal
    last_wp = len(fs.nav.mission) - 2        # the final NAV_WAYPOINT (core index)
    s = plant.s
    xs, ys, rows = res.xs, res.ys, res.rows
    first_leg = Leg(scn.path[0], scn.path[1]) if len(scn.path) > 1 else None
    gst = fs.guidance.status
    nav = fs.nav
    guid_seen = None
    decoder = StepDecoder()
    dstep, sstep, fstep, set_battery, set_imu = decoder.step, sim.step, fs.step, fs.set_battery, fs.set_imu
    penu, pwire, pstep, take = sim.position_enu, wire_lpn_att_values, decoder.position_values_step, decoder.take
    kernel = link_kernel()        # the usual step through the link, compiled (None: interpreted)
    pwm = (0.0, 0.0, 0.0, 0.0)
    sv = s.tolist()               # the plant state as Python floats (after each plant step)
    has_events, plant_step, wind_step, collided = fs.has_events, plant.step, wind.step, world.collided
    xs_append, ys_append = xs.append, ys.append
    gx, gy = goal
    takeoff_t = move_t = goal_t = None
    # faults.motors_off_at: from this step on the rotors get no command (fault injection)
    k_off = n_max + 1 if scn.motors_off_at is None else int(math.ceil(scn.motors_off_at * exchange_hz - 1e-9))
    OFF = (0.0, 0.0, 0.0, 0.0)

    wall0 = time.perf_counter()
    cpu0 = time.process_time()
    # the canonical start (as `uqh-gcs fly` over UDP with the simulator held at step 0):
    # the disarmed answer to step 0 (k = -1), then AUTO and arm, then time runs (k = 0
    # reuses that answer, as the simulator's re-sent step 0 gets the same commands).
    # Each step is taken as the autopilot's simulator port takes it
    # (autopilot/endpoint/simport.py): the link's float32 fields decoded, battery and
    # IMU first, a rejected step answered with the last commands.
    k = 0
    for k in range(-1, n_max):
        if k != 0:
            ks = k if k > 0 else 0
            t_us = ks * dt_us
            # the usual step (position and attitude only) through the compiled link, or as
            # flat values; the others (IMU, battery, no position) as the simulator sends them
            e = None if imu_every_step else penu(plant, ks, sv)
            r = kernel(*e) if kernel is not None and e is not None else None
            if r is not None and r[0] != LINK_INTERPRETED:
                meas = take(Measurement(t_us / 1e6, *r[1:]) if r[0] == LINK_OK else None)
                if meas is not None:
                    pwm = wire_pwm(fstep(meas))
            else:
                v = lpn_att_values(t_us, *e) if e is not None else None
                w = pwire(v) if v is not None else None
                if w is not None:
                    meas = pstep(t_us, w)
                    if meas is not None:
                        pwm = wire_pwm(fstep(meas))
                else:
                    f = sstep(plant, ks, imu_every_step) if v is None else [(ID_LPN, v[:7]), (ID_ATT, v[7:])]
                    meas, imu, batt = dstep(t_us, wire_step(f))
                    if batt is not None:
                        set_battery(batt)
                    if meas is not None:
                        if imu is not None:
                            set_imu(imu)
                        pwm = wire_pwm(fstep(meas))
        if k < 0:
            nav.set_mode(Mode.AUTO)
            nav.arm()
            continue
        t = k * dt_us / 1e6
        # events
        if has_events():
            for ev in fs.take_events():
                if isinstance(ev, ItemReached):
                    if ev.index == last_wp:
                        res.reached_goal = True
                elif ev.severity <= 6:    # INFO and above, as a ground station shows them
                    res.events.append((round(t, 3), ev.text))
        t_next = (k + 1) * dt_us / 1e6
        if k >= k_off:
            pwm = OFF
        hit = plant_step(pwm, t_next, wind_step(dt))
        sv = s.tolist()           # Python floats: cheaper to read than numpy's
        x = sv[0]
        y = sv[1]
        xs_append(x)
        ys_append(y)
        if takeoff_t is None and sv[2] > 0.1:
            takeoff_t = t_next
        if move_t is None and sv[3] * sv[3] + sv[4] * sv[4] > 0.25:
            move_t = t_next
        if goal_t is None and math.hypot(x - gx, y - gy) < 5.0:
            goal_t = t_next
        if hit is not None and hit.crash:
            # the ground touched faster than a landing: the flight ends here, whatever
            # was reached before (docs/contract.md §3)
            res.crash = hit
            res.outcome = Outcome.CRASH
            k += 1
            break
        if collided(x, y):
            res.collided = True
            res.outcome = Outcome.COLLISION
            k += 1
            break
        # the guidance quantities of this step, against the mission leg
        if gst.leg is not None and guid_seen != gst.n_updates:
            guid_seen = gst.n_updates
            leg_id = fs.guidance.leg_seq
            res.truth_eps.append((t, gst.leg.xtrack(x, y), leg_id))
            res.pred.append((t, gst.eps_hat_m, gst.eps_hat_raw_m, leg_id))
        if (k + 1) % log_every == 0:   # rows at multiples of 1/log_hz, as the sim's truth log
            # before the mission leg is active, against the path's first leg
            leg = gst.leg if gst.leg is not None else first_leg
            eps_true = leg.xtrack(x, y) if leg else 0.0
            mode = nav.mode.value
            if gst.follow == AVOID and isinstance(nav.target, FlyLeg):
                mode += ":avoid"
            rows.append((round(t_next, 4), x, y, *sv[2:9],
                         eps_true, gst.eps_hat_m if gst.leg is not None else eps_true, mode, *pwm))
        if nav.no_path and stop_on_no_path:
            res.outcome = Outcome.NO_PATH
            k += 1
            break
        if nav.landed and not nav.armed and takeoff_t is not None and sv[2] <= 0.0:
            # disarmed, and the vehicle on the ground (disarmed in the air, it falls first)
            res.landed_t = t_next
            res.outcome = Outcome.GOAL_REACHED if res.reached_goal else Outcome.TIMEOUT
            k += 1
            break
    else:
        k = n_max
    res.wall_time_s = time.perf_counter() - wall0
    res.cpu_time_s = time.process_time() - cpu0
    res.takeoff_t, res.move_t, res.goal_t = takeoff_t, move_t, goal_t
    res.battery = sim.battery
    res.touchdown = plant.impact
    res.rejected_steps = decoder.rejected
    res.predicted_steps = decoder.predicted
    res.sim_time_s = k * dt
    return res
