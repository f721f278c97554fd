"""The soak's repeated flights inside one process, to see what grows.

The autopilot's two sans-IO objects (`autopilot.flight.FlightStack`,
`autopilot.mavserver.VehicleServer`) are driven exactly as `autopilot.process` drives
them: the simulator's sensor datagram through `FastCodec` and `measurement_from_fields`,
`server.poll()` every 5 ms of (simulated) wall time and after steps that are due, every
outgoing message packed by a pymavlink `MAVLink` as `UdpLink.pack` does, and the ground
station's messages parsed by the same kind of parser as `UdpLink.parse`. The plant and
sensors are the simulator's. Per flight: the mission (forward or back) uploaded by the
shared `missionproto.Uploader`, AUTO, arm, fly to the landing; every few flights a full
parameter list; a second "ground station" re-uploading the fence in flight and the
mission after each landing.

tracemalloc snapshots (and counts of live objects per type) after warm-up flights and
after N more are compared: what grew, per allocation site.
"""
from __future__ import annotations

import dataclasses
import gc
import math
import os
import tracemalloc
from collections import Counter

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from autopilot.flight import FlightStack  # noqa: E402
from autopilot.common.frames import GeoOrigin  # noqa: E402
from autopilot.mavlink.items import FENCE, MISSION, obstacles_fence_items, scenario_mission_items  # noqa: E402
from autopilot.endpoint.server import VehicleServer
from autopilot.endpoint.storage import Storage  # noqa: E402
from autopilot.mavlink.missionproto import Uploader  # noqa: E402
from autopilot.params import Params  # noqa: E402
from autopilot.mavlink.simlink import ID_ATT, ID_LPN, FastCodec, measurement_from_fields  # noqa: E402
from uqh_sitl.model.plant import Plant  # noqa: E402
from uqh_sitl.scenarios.scenario import load_scenario  # noqa: E402
from uqh_sitl.world.sensors import Sensors, Wind  # noqa: E402
from uqh_sitl.model.vehicle import load_vehicle  # noqa: E402

from .harness import REPO, rss_kb  # noqa: E402

DT_US = 4000
GCS_PERIOD_S = 0.005


class _Link:
    """What VehicleServer.handle gets as a link: a name."""
    def __init__(self, name):
        self.name = name


class InProcessSitl:
    def __init__(self, scenario="paper-2", storage=None, rtf=30.0):
        self.scn = load_scenario(scenario)
        self.origin = GeoOrigin(*self.scn.home)
        veh = load_vehicle()
        self.plant = Plant(veh, 1000.0, x=self.scn.start[0], y=self.scn.start[1], z=0.0,
                           psi=math.radians(self.scn.start_heading_deg))
        self.sensors = Sensors(self.scn.noise, 0)
        self.wind = Wind(self.scn.wind_mean, self.scn.gust_std, self.scn.gust_tau, 0)
        self.fs = FlightStack(Params())
        self.server = VehicleServer(self.fs, Storage(storage))
        self.server.set_origin(*self.scn.home)
        self.sim_codec = FastCodec(200, 1)
        self.ap_codec = FastCodec(1, 1)
        self.vpack = mav.MAVLink(None, srcSystem=1, srcComponent=1)      # the vehicle's packer
        self.gcs_pack = {n: mav.MAVLink(None, srcSystem=255, srcComponent=190 + i) for i, n in enumerate("ab")}
        self.vparse = mav.MAVLink(None)
        self.vparse.robust_parsing = True
        self.gparse = mav.MAVLink(None)
        self.gparse.robust_parsing = True
        self.links = {n: _Link(n) for n in "ab"}
        self.k = 0
        self.t_wall = 0.0           # simulated wall clock: sim time / rtf
        self.rtf = rtf
        self.next_poll = 0.0
        self.inbox = {n: [] for n in "ab"}      # messages to each ground station
        back = dataclasses.replace(self.scn, path=list(reversed(self.scn.path)))
        self.missions = [scenario_mission_items(self.scn, self.origin), scenario_mission_items(back, self.origin)]
        self.fence = obstacles_fence_items(self.scn.obstacles, self.origin)
        self.pwm = (0.0, 0.0, 0.0, 0.0)
        self.flights = 0
        self.param_lists = 0
        self.stress_uploads = 0

    # -- the vehicle's process loop ------------------------------------------------------------
    def _dispatch(self, out):
        for link, peer, msg in out:
            data = msg.pack(self.vpack)
            for n in ([link.name] if link is not None else list(self.links)):
                if peer is None or peer == n:
                    for m in self.gparse.parse_buffer(data) or []:
                        self.inbox[n].append(m)

    def to_vehicle(self, name, msg):
        data = msg.pack(self.gcs_pack[name])
        for m in self.vparse.parse_buffer(data) or []:
            self._dispatch(self.server.handle(m, self.links[name], name, self.t_wall))

    def step(self):
        t_us = self.k * DT_US
        meas = self.sensors.measure(self.plant.s, t_us / 1e6)
        fast, _ = FastCodec.split(self.sim_codec.sensors(t_us, meas))
        lpn = att = None
        for msgid, fields in fast:
            if msgid == ID_LPN:
                lpn = fields
            elif msgid == ID_ATT:
                att = fields
        m = measurement_from_fields(lpn, att)
        self.pwm = self.fs.step(m)
        self.server.on_measurement(m)
        self.ap_codec.actuators(t_us, self.pwm, self.fs.armed)
        self.k += 1
        self.plant.step(self.pwm, self.k * DT_US / 1e6, self.wind.step(DT_US / 1e6))
        self.t_wall = self.k * DT_US / 1e6 / self.rtf
        if self.t_wall >= self.next_poll or self.server.t_sim >= self.server._next_any:
            self.next_poll = self.t_wall + GCS_PERIOD_S
            self._dispatch(self.server.poll(self.t_wall))

    # -- ground stations -----------------------------------------------------------------------
    def _service(self, name, machine):
        for msg in machine.start(self.t_wall):
            self.to_vehicle(name, msg)
        return machine

    def _pump(self, name, machine):
        box, self.inbox[name] = self.inbox[name], []
        for m in box:
            for out in machine.handle(m, self.t_wall):
                self.to_vehicle(name, out)
        for out in machine.tick(self.t_wall):
            self.to_vehicle(name, out)

    def upload(self, name, items, mt=MISSION, max_steps=20000):
        up = self._service(name, Uploader(items, mission_type=mt))
        for _ in range(max_steps):
            self._pump(name, up)
            if up.done:
                return up.result
            self.step()
        return None

    def command(self, name, cmd, *p):
        p = list(p) + [0.0] * (7 - len(p))
        self.to_vehicle(name, mav.MAVLink_command_long_message(1, 1, cmd, 0, *p))

    def fly_once(self, stress=True, param_list=False, max_steps=60000):
        """Upload the next mission, AUTO, arm, fly to the landing. Meanwhile the second
        ground station re-uploads the fence every 2 s of sim time (a mission re-upload
        in flight restarts the mission from item 0, so the flight would never land) and
        after the landing re-uploads the mission; a parameter list when asked."""
        items = self.missions[self.flights % 2]
        if self.upload("a", items) != 0:
            raise RuntimeError("upload refused")
        if self.flights == 0:
            self.upload("a", self.fence, FENCE)
        self.command("a", mav.MAV_CMD_DO_SET_MODE, 1, 3)
        self.command("a", mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if param_list:
            self.to_vehicle("b", mav.MAVLink_param_request_list_message(1, 1))
            self.param_lists += 1
        stress_up = None
        armed_seen = False
        for i in range(max_steps):
            self.step()
            self.inbox["a"].clear()
            if stress:
                if stress_up is None and i % 500 == 250:
                    stress_up = self._service("b", Uploader(self.fence, mission_type=FENCE))
                if stress_up is not None:
                    self._pump("b", stress_up)
                    if stress_up.done:
                        stress_up = None
                        self.stress_uploads += 1
                else:
                    self.inbox["b"].clear()
            armed_seen |= self.fs.armed
            if armed_seen and not self.fs.armed:
                break
        self.landed_ok = self.fs.landed and not self.fs.armed
        if stress:
            self.upload("b", items)
            self.inbox["b"].clear()
            self.stress_uploads += 1
        self.flights += 1
        return self.fs.seq


def type_counts() -> Counter:
    gc.collect()
    return Counter(type(o).__name__ for o in gc.get_objects())


def investigate(warmup=5, flights=30, traced=8, top=15, log=print) -> dict:
    """Warm-up flights; then `flights` more untraced (RSS and live objects per type
    before/after: cheap); then tracemalloc over `traced` more (per allocation site).
    A full flight costs ~6 s of CPU; tracing multiplies that, hence fewer."""
    sitl = InProcessSitl()
    for i in range(warmup):
        sitl.fly_once(param_list=True)
    rss0, types0 = rss_kb(os.getpid()), type_counts()
    for i in range(flights):
        sitl.fly_once(param_list=True)
        if (i + 1) % 10 == 0:
            log(f"leak: {i + 1} untraced flights, RSS {rss_kb(os.getpid()) / 1024:.2f} MB")
    rss1, types1 = rss_kb(os.getpid()), type_counts()
    tdiff = {k: types1[k] - types0.get(k, 0) for k in types1 if types1[k] != types0.get(k, 0)}
    tracemalloc.start(6)
    sitl.fly_once(param_list=True)           # tracing's own warm-up
    gc.collect()
    snap0 = tracemalloc.take_snapshot()
    for i in range(traced):
        sitl.fly_once(param_list=True)
    gc.collect()
    snap1 = tracemalloc.take_snapshot()
    tracemalloc.stop()
    filt = [tracemalloc.Filter(False, tracemalloc.__file__), tracemalloc.Filter(False, "<frozen*>")]
    diffs = snap1.filter_traces(filt).compare_to(snap0.filter_traces(filt), "traceback")
    total = sum(d.size_diff for d in diffs)
    grew = [d for d in diffs if d.size_diff > 0][:top]
    return {
        "warmup": warmup, "flights": flights, "traced_flights": traced,
        "last_flight_landed": sitl.landed_ok, "stress_uploads": sitl.stress_uploads, "param_lists": sitl.param_lists,
        "rss_kb": (rss0, rss1), "rss_per_flight_kb": (rss1 - rss0) / flights,
        "objects_per_flight": {k: v / flights for k, v in sorted(tdiff.items(), key=lambda kv: -abs(kv[1]))[:top]},
        "traced_growth_bytes": total, "traced_per_flight_bytes": total / traced,
        "top": [{"size_diff": d.size_diff, "count_diff": d.count_diff,
                 "where": [f"{f.filename.split('site-packages/')[-1].replace(str(REPO) + '/', '')}:{f.lineno}"
                           for f in reversed(d.traceback)][:6]}      # most recent frame first
                for d in grew],
    }
