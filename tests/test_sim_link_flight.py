"""Whole flights over the sim link in memory (the simulator's datagrams, encoded, through
the autopilot's SimPort, and its answers decoded back), against `uqh-sitl run`: the same
flight, step for step, with the battery, the IMU and a position loss on the link; and
what a position loss does to the measurements."""
import math
from dataclasses import replace

import pytest

from autopilot.common.modes import Mode
from autopilot.endpoint.simport import SimPort
from autopilot.flight import FlightStack
from autopilot.common.frames import GeoOrigin
from autopilot.mavlink.items import fence_to_obstacles, mission_to_enu, obstacles_fence_items, scenario_mission_items
from autopilot.mavlink.simlink import ID_ACT, FastCodec
from autopilot.mavlink.wire import MavWire
from autopilot.params import Params
from uqh_sitl.model.plant import Plant
from uqh_sitl.runner.run import run_scenario
from uqh_sitl.scenarios.scenario import load_scenario
from uqh_sitl.world.sensors import Wind
from uqh_sitl.runner.simstep import SimSensors
from uqh_sitl.model.vehicle import load_vehicle
from uqh_sitl.world.obstacles import World
from vehicle import Vehicle

pytestmark = pytest.mark.flight


class NullServer:
    def set_origin(self, *a):
        pass

    def on_measurement(self, m):
        pass


def fly_over_the_link(scn, seed=0):
    """run_scenario's flight, but every step crosses the link as bytes: the simulator's
    SimSensors frames -> SimPort -> HIL_ACTUATOR_CONTROLS -> the plant. Returns the
    true positions at every step, the flight stack and the port."""
    vehicle = load_vehicle()
    params = Params()
    params.set("WPNAV_SPEED", scn.speed * 100.0)   # cm/s
    plant = Plant(vehicle, 1000.0, x=scn.start[0], y=scn.start[1], z=0.0, psi=math.radians(scn.start_heading_deg))
    sim = SimSensors.for_scenario(scn, vehicle, 4000, seed)
    wind = Wind(scn.wind_mean, scn.gust_std, scn.gust_tau, seed)
    world = World(scn.obstacles, body_radius_m=vehicle.L_m)
    origin = GeoOrigin(*scn.home)
    fs = FlightStack(params, obstacles=fence_to_obstacles(obstacles_fence_items(scn.obstacles, origin), origin)[0],
                     mission=mission_to_enu(scenario_mission_items(scn, origin), origin))
    port = SimPort(fs, NullServer(), 1, MavWire(1, 1).parse)
    codec = FastCodec(200, 1)
    xs, ys = [], []
    sent = {}

    def exchange(k):
        # a step is measured once; a repeat re-sends the same datagram (as uqh-sitl does)
        data = sent.get(k) or b"".join(codec.frame(i, *f) for i, f in sim.step(plant, k))
        sent.clear()
        sent[k] = data
        for msgid, f in FastCodec.split(port.receive(data, ("127.0.0.1", 1), 0.0))[0]:
            if msgid == ID_ACT and f[0] == k * 4000:
                return f[2:6]
        raise AssertionError(f"step {k} not answered")

    exchange(0)                              # held at step 0 until armed, as `uqh-gcs fly`
    fs.nav.set_mode(Mode.AUTO)
    fs.nav.arm()
    took_off = False
    for k in range(int(round(scn.duration * 250))):
        pwm = exchange(k)
        fs.take_events()
        plant.step(pwm, (k + 1) * 0.004, wind.step(0.004))
        xs.append(float(plant.s[0]))
        ys.append(float(plant.s[1]))
        took_off |= plant.s[2] > 0.1
        if world.collided(plant.s[0], plant.s[1]) or fs.nav.no_path or \
                (fs.nav.landed and not fs.nav.armed and took_off):
            break
    return xs, ys, fs, port


@pytest.mark.parametrize("imu_every_step", [False, True])
def test_in_process_run_is_the_flight_over_the_link(imu_every_step):
    """paper-2-noisy (noise, gusts), a battery drained 20x from 60 %, and the position
    lost from 20 s to 20.8 s (shorter than the EKF failsafe's 1 s, which would land):
    uqh-sitl run and the link fly the same, bit for bit."""
    scn = replace(load_scenario("paper-2-noisy"), battery_charge_pct=60.0, battery_drain=20.0,
                  position_lost_at=20.0, position_lost_for=0.8)
    res = run_scenario(scn, seed=3, imu_every_step=imu_every_step)
    xs, ys, fs, port = fly_over_the_link(scn, seed=3)
    assert res.outcome == "goal_reached"
    assert len(xs) == len(res.xs) > 9000
    assert xs == [float(x) for x in res.xs] and ys == [float(y) for y in res.ys]
    assert port.stats["predicted"] == res.predicted_steps == 200      # 0.8 s at 250 Hz
    assert port.stats["rejected"] == res.rejected_steps == 0
    # the battery the flight stack saw is the same one
    assert fs.battery.voltage_v == round(res.battery.voltage_v, 3)
    assert fs.battery.consumed_mah == round(res.battery.consumed_mah)
    assert fs.battery.remaining_pct < 60


def test_position_loss_steps_are_predicted_close_to_the_truth():
    """The in-memory vehicle takes off; the position stream stops at 6 s: the flight
    stack gets pos_valid=False measurements whose position, predicted from the IMU,
    stays within centimetres of the truth (noise-free scenario), and the attitude keeps
    coming."""
    v = Vehicle("paper-2", position_lost_at=6.0)
    seen = []
    step = v.flight.step

    def spy(m):
        seen.append((m.t, m.pos_valid, m.x, m.y, m.z, m.phi, v.pos))
        return step(m)
    v.flight.step = spy
    v.step(300)                                   # sensors and origin flowing
    assert v.command(176, 1, 4) == 0              # GUIDED
    assert v.command(400, 1) == 0                 # arm
    assert v.command(22, 0, 0, 0, 0, 0, 0, 5) == 0
    v.run_until(lambda: v.t > 8.0, 10)
    lost = [s for s in seen if not s[1]]
    assert lost and abs(lost[0][0] - 6.0) < 1e-9 and all(s[0] >= 6.0 for s in lost)
    assert all(s[1] for s in seen if s[0] < 6.0)
    # the prediction at step k is compared with the truth the plant had at that step
    worst = max(math.dist(s[2:5], s[6]) for s in lost)
    assert worst < 0.05, worst
    assert v.simport.stats["predicted"] == len(lost)
    # every datagram after 6 s lacked LOCAL_POSITION_NED: the fault is on the link
    assert v.sim.position_ok(int(5.996e6)) and not v.sim.position_ok(int(6e6))


def test_the_harness_carries_battery_and_imu_to_the_flight_stack():
    v = Vehicle("paper-2", charge_pct=40.0)
    v.step(30)
    assert v.flight.battery is not None and v.flight.battery.remaining_pct == 40
    # on the ground, motors off: the 5 W of avionics from 3 x 3.80 V through 30 mOhm
    assert math.isclose(v.flight.battery.voltage_v, 11.4 - 5.0 / 11.4 * 0.03, abs_tol=1e-3)
    assert v.flight.imu is not None and math.isclose(v.flight.imu.az_mps2, -9.81, rel_tol=1e-6)
    assert v.simport.stats["steps"] == 30
