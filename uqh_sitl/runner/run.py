"""Plant and flight stack in one process, no sockets, full speed (`uqh-sitl run`).

The loop is the lockstep of docs/contract.md §3 without the transport: the flight
stack answers sensor step k, the plant integrates that answer over one exchange
period, and so on, so the result is the same as over UDP for the same seed. This is
the one module outside the autopilot that builds the whole flight stack, through the
autopilot's own composition (autopilot/compose.py).
"""
from __future__ import annotations

import math
import time

from autopilot.common.cli import Outcome
from autopilot.common.events import ItemReached
from autopilot.common.frames import GeoOrigin
from autopilot.common.geometry import Leg
from autopilot.common.messages import AVOID, FlyLeg, Measurement
from autopilot.common.modes import Mode
# the composition of the flight stack is the autopilot's (autopilot/compose.py); make_params
# and LAW_NAMES are re-exported for the simulator's other modules, which never import it
from autopilot.compose import LAW_NAMES, Params, flight_stack, law_name, make_params  # noqa: F401
from autopilot.mavlink.items import obstacles_fence_items, scenario_mission_items
from autopilot.mavlink.simlink import ID_ATT, ID_LPN, StepDecoder, lpn_att_values, wire_lpn_att_values, wire_pwm, \
    wire_step

from ..model.plant import Plant
from ..model.vehicle import VehicleParams, load_vehicle
from ..scenarios.scenario import Scenario
from ..world.obstacles import World
from ..world.rangefinder import Rangefinder, senses
from ..world.sensors import Wind
from .result import RunResult
from .simstep import LINK_INTERPRETED, LINK_OK, SimSensors, exchange_period_us, link_kernel


def run_scenario(scn: Scenario, seed: int = 0, params: Params | None = None,
                 vehicle: VehicleParams | None = None, physics_hz: float = 1000.0,
                 exchange_hz: float = 250.0, log_hz: float = 50.0,
                 stop_on_no_path: bool = True, imu_every_step: bool = False,
                 proximity: bool | None = None) -> RunResult:
    """One flight in one process (docs/contract.md §2). imu_every_step: hand the flight
    stack the IMU at every step as the simulator port does; by default only where the
    flight uses it (the steps without a position), which is the same flight for ~10 %
    less time per step (tests/test_simlink.py checks both against the link). proximity:
    simulate the rangefinder (OBSTACLE_DISTANCE, uqh_sitl/world/rangefinder.py); None:
    when the scenario holds an obstacle with known: false."""
    vehicle = vehicle or load_vehicle()
    params = params or make_params()
    if scn.speed:
        params.set("WPNAV_SPEED", scn.speed * 100.0)   # cm/s (ArduCopter units)
    plant = Plant(vehicle, physics_hz, x=scn.start[0], y=scn.start[1], z=0.0,
                  psi=math.radians(scn.start_heading_deg))
    dt_us = exchange_period_us(exchange_hz)
    sim = SimSensors.for_scenario(scn, vehicle, dt_us, seed)
    wind = Wind(scn.wind_mean, scn.gust_std, scn.gust_tau, seed)
    world = World(scn.obstacles, body_radius_m=vehicle.L_m, motion=scn.motion)
    sensing = senses(scn) if proximity is None else proximity
    rf = Rangefinder.for_vehicle(vehicle, scn.obstacles, seed, scn.motion) if sensing else None
    # mission and fence pass through the MAVLink items, as over the link
    origin = GeoOrigin(*scn.home)
    fs = flight_stack(params, obstacles_fence_items(scn.known_obstacles, origin), scenario_mission_items(scn, origin),
                      origin)
    fc = fs.follower.cfg      # the settings as flown, in SI units (the stage's typed config)
    res = RunResult(scn, [], [], [], law=law_name(params["GD_LAW"]),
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
    plant_step, wind_step, collided = plant.step, wind.step, world.collided
    # the stages' event lists (take_events clears them in place): fs.has_events without a call
    nav_ev, fol_ev, saf_ev = fs.nav.events, fs.follower.events, fs.safety.events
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
        if rf is not None and k != 0 and rf.due(max(k, 0) * dt_us):
            # the scan goes with this step's sensor datagram, as the simulator sends it
            # (step 0's is flown at k = -1, see above)
            fs.set_proximity(rf.wire_scan(max(k, 0) * dt_us, sv[0], sv[1], sv[8]))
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
        if nav_ev or fol_ev or saf_ev:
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
        if collided(x, y, t_next):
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
    if rf is not None:
        so = fs.sensed
        res.sensed, res.sensed_replans = True, so.replans
        res.sensed_points = [tuple(p) for p in so.db.history]
        res.sensed_shapes = list(so.shapes)
    return res
