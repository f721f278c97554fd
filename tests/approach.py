"""One flight in memory straight at an obstacle: the plant and the whole flight stack
(no link, no noise), GUIDED take-off, then a GUIDED velocity re-sent every second
straight at the obstacle, the planner off (AVD_ENABLE 0), so only the safety layer
(autopilot/avoidance/safety.py) stands between the demand and the obstacle. For
tests/test_safety.py and bench/avoid.py."""
from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.common.messages import Measurement
from autopilot.common.modes import Mode
from autopilot.flight import FlightStack
from autopilot.params import Params
from uqh_sitl.model.plant import Plant
from uqh_sitl.world.sensors import Wind
from uqh_sitl.model.vehicle import load_vehicle

DT = 0.004


@dataclass
class Approach:
    min_dist_m: float        # closest the vehicle came to the obstacle's outline
    entry_m: float           # how deep into AVOID_MARGIN (<= 0: never inside)
    peak_speed_mps: float
    collided: bool
    acted: bool              # the safety layer limited the demand
    events: list
    end_speed_mps: float


def fly_at(obstacle, start, v_demand, params=None, wind=(0.0, 0.0), gust_std=0.0, seed=0,
           max_s=40.0, vehicle=None, trace=None, goto=None) -> Approach:
    """Take off at `start` (x, y) to 10 m, then fly v_demand (vx, vy) ENU in GUIDED
    until the vehicle has stopped (or max_s after the demand starts); v_demand None
    and goto (x, y): a GUIDED go-to there instead (a leg: COURSE setpoints). trace: a list
    that gets (t, x, y, vx, vy, limited vx, limited vy, acting, distance) per step."""
    p = {"AVD_ENABLE": 0}
    p.update(params or {})
    fs = FlightStack(Params(p), obstacles=[obstacle])
    veh = vehicle or load_vehicle()
    d = v_demand if v_demand is not None else (goto[0] - start[0], goto[1] - start[1])
    plant = Plant(veh, 1000.0, x=start[0], y=start[1], z=0.0, psi=math.atan2(d[1], d[0]))
    v_slow = 0.5 * (math.hypot(*v_demand) if v_demand is not None else 5.0)
    w = Wind(wind, gust_std, 2.0, seed)
    nav = fs.nav
    margin = fs.safety.cfg.margin_m
    s = plant.s
    m = Measurement()
    t = 0.0
    t_cmd = None
    t_sent = -1.0
    min_d = math.inf
    peak = 0.0
    acted = False
    collided = False
    events = []
    slowed = False
    for k in range(int((max_s + 20.0) / DT)):
        sv = s.tolist()
        m.t = t
        m.x, m.y, m.z, m.vx, m.vy, m.vz, m.phi, m.theta, m.psi, m.phi_rate, m.theta_rate, m.psi_rate = sv[:12]
        pwm = fs.step(m)
        if k == 5:                   # after the first measurements (the arming checks)
            nav.set_mode(Mode.GUIDED)
            nav.arm()
            nav.takeoff(10.0)
        if t_cmd is None and sv[2] > 9.5 and k > 10:
            t_cmd = t
        if t_cmd is not None:
            if v_demand is None:
                if t_sent < 0.0:
                    t_sent = t
                    nav.guided_position(goto[0], goto[1], 10.0)
            elif t - t_sent >= 1.0:
                t_sent = t
                nav.guided_velocity(v_demand[0], v_demand[1], 0.0)
            d = obstacle.distance(sv[0], sv[1])
            min_d = min(min_d, d)
            U = math.hypot(sv[3], sv[4])
            peak = max(peak, U)
            acted = acted or fs.safety.acting
            if trace is not None:
                sp = fs._sp_safe if fs.safety.acting else fs.guidance.sp
                trace.append((t, sv[0], sv[1], sv[3], sv[4], sp.vx_mps, sp.vy_mps, fs.safety.acting, d))
            if d == 0.0:
                collided = True
                break
            if peak > v_slow and U < 0.2:
                slowed = True
            if (slowed and t - t_cmd > 2.0) or t - t_cmd > max_s:
                break
        if fs.has_events():
            events += [e.text for e in fs.take_events()]
        plant.step(pwm, t + DT, w.step(DT))
        t += DT
    return Approach(min_d, margin - min_d, peak, collided, acted, events, math.hypot(s[3], s[4]))
