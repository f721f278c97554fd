"""The whole vehicle in memory, for the fast tier: the autopilot's sans-IO objects
(FlightStack, VehicleServer, SimPort) and the simulator's plant and sensors, joined by
encoded MAVLink bytes, with explicit clocks (sim time in 4 ms steps, wall time set by
the test). No sockets, no processes: what `uqh-autopilot` does, minus the select()."""
from __future__ import annotations

import math

from autopilot.endpoint.server import VehicleServer
from autopilot.endpoint.simport import SimPort
from autopilot.endpoint.storage import Storage
from autopilot.flight import FlightStack
from autopilot.mavlink.dialect import mav
from autopilot.mavlink.simlink import ID_ACT, FastCodec
from autopilot.mavlink.wire import MavWire
from autopilot.params import Params
from uqh_sitl.model.plant import Plant
from uqh_sitl.scenarios.scenario import load_scenario
from uqh_sitl.runner.simstep import SimSensors
from uqh_sitl.model.vehicle import load_vehicle

GCS_PEER = ("127.0.0.1", 14550)   # a name for the ground station's address; never used as a socket


class Vehicle:
    def __init__(self, scenario: str = "paper-2", storage=None, signing_key=None, params=None, seed=0,
                 start=None, **sim):
        """sim: SimSensors overrides (charge_pct, drain, position_lost_at, position_lost_for)."""
        scn = load_scenario(scenario)
        self.scenario = scn
        self.flight = FlightStack(Params(params or {}))
        self.server = VehicleServer(self.flight, Storage(storage), signing_key=signing_key)
        self.ap_gcs = MavWire(1, 1, link_id=1)         # the autopilot's end of the GCS link
        self._key = signing_key
        self.ap_gcs.set_signing(signing_key, 1.8e9)
        self.ap_sim = MavWire(1, 1)                    # its end of the simulator link
        self.simport = SimPort(self.flight, self.server, 1, self.ap_sim.parse)
        sx, sy = start if start is not None else scn.start
        vehicle = load_vehicle()
        self.plant = Plant(vehicle, x=sx, y=sy, psi=math.radians(scn.start_heading_deg))
        self.sim = SimSensors.for_scenario(scn, vehicle, 4000, seed, **sim)   # IMU, battery, faults
        self.sensors = self.sim.sensors
        self.sim_codec = FastCodec(200, 1)
        self.sim_wire = MavWire(200, 1)
        self.home = scn.home
        self.gcs = MavWire(255, 190)                   # one ground station
        self.k = 0
        self.wall = 1000.0                             # wall-clock seconds, moved by the test
        self.inbox: list = []                          # what the ground station received, decoded
        self.sent_bytes: list = []                     # the vehicle's datagrams, encoded
        self.server.unix_offset = 1.7e9 - self.wall    # SYSTEM_TIME: a fixed unix epoch
        self.server.on_reboot.append(self._rebooted)   # PREFLIGHT_REBOOT_SHUTDOWN, as the process
        self.server.on_sysid.append(lambda sysid: self.ap_gcs.set_ids(sysid, 1))

    # -- the ground station's side ----------------------------------------------------------
    def send(self, msg, signed_by: MavWire | None = None):
        """A ground-station message, encoded, through the autopilot's parser and server."""
        data = (signed_by or self.gcs).pack(msg)
        self.send_bytes(data)

    def send_bytes(self, data: bytes):
        for m in self.ap_gcs.parse(data):
            self._deliver(self.server.handle(m, "gcs", GCS_PEER, self.wall))

    def _deliver(self, out):
        for _link, _peer, msg in out:
            data = self.ap_gcs.pack(msg)
            self.sent_bytes.append(data)
            self.inbox += self.gcs.parse(data)
        if self.server.signing_key != self._key:       # as the process does after each dispatch
            self._key = self.server.signing_key
            self.ap_gcs.set_signing(self._key, self.wall)

    def poll(self):
        self._deliver(self.server.poll(self.wall))

    def _rebooted(self, flight):
        """After a reboot the new flight stack takes the simulator link (as the process)."""
        self.flight = flight
        self.simport.flight = flight

    def take(self, mtype, cond=None):
        """Remove and return the received messages of a type (and condition)."""
        got, keep = [], []
        for m in self.inbox:        # one pass (`m not in got` compared whole messages)
            (got if m.get_type() == mtype and (cond is None or cond(m)) else keep).append(m)
        self.inbox = keep
        return got

    def last(self, mtype):
        got = [m for m in self.inbox if m.get_type() == mtype]
        return got[-1] if got else None

    def command(self, cmd, *params, is_int=False, frame=0):
        """COMMAND_LONG (or COMMAND_INT) -> the COMMAND_ACK's result."""
        p = list(params) + [0.0] * (7 - len(params))
        if is_int:
            self.send(mav.MAVLink_command_int_message(1, 1, frame, cmd, 0, 0, p[0], p[1], p[2], p[3],
                                                      int(p[4]), int(p[5]), p[6]))
        else:
            self.send(mav.MAVLink_command_long_message(1, 1, cmd, 0, *p))
        acks = self.take("COMMAND_ACK", lambda a: a.command == cmd)
        assert len(acks) == 1, f"{len(acks)} COMMAND_ACKs for command {cmd}"
        return acks[0].result

    # -- the simulator's side ---------------------------------------------------------------
    def step(self, n: int = 1, poll: bool = True):
        """n exchange steps of 4 ms in lockstep, the wall clock moving with sim time."""
        for _ in range(n):
            t_us = self.k * 4000
            data = b"".join([self.sim_codec.frame(i, *f) for i, f in self.sim.step(self.plant, self.k)])
            if self.k == 0 or self.k % 250 == 0:
                lat, lon, alt = self.home
                data = self.sim_wire.pack(mav.MAVLink_gps_global_origin_message(
                    int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)), 0)) + data
            answer = self.simport.receive(data, now=self.wall)
            pwm = (0.0, 0.0, 0.0, 0.0)
            for msgid, f in FastCodec.split(answer or b"")[0]:
                if msgid == ID_ACT and f[0] == t_us:
                    pwm = f[2:6]
            self.k += 1
            self.plant.step(pwm, self.k * 0.004)
            self.wall += 0.004
            if poll:
                self.poll()

    def run_until(self, pred, max_s: float, what: str = "the condition"):
        """Step until pred() holds (checked every 40 ms of sim time), at most max_s."""
        for _ in range(int(max_s / 0.04) + 1):
            if pred():
                return
            self.step(10)
        raise AssertionError(f"{what} not met within {max_s} s of sim time")

    @property
    def t(self) -> float:
        return self.k * 0.004

    @property
    def pos(self):
        s = self.plant.s
        return float(s[0]), float(s[1]), float(s[2])

    # -- helpers for navigation tests (missions, GUIDED, failsafes) ---------------------------
    def transfer(self, machine, max_s: float = 20.0):
        """Run a ground-station mission-protocol machine (missionproto Uploader,
        Downloader, Clearer) against the vehicle, the wall clock moving, sim time not."""
        for msg in machine.start(self.wall):
            self.send(msg)
        for _ in range(int(max_s / 0.1)):
            if machine.done:
                return machine
            for m in list(self.inbox):
                self.inbox.remove(m)
                for out in machine.handle(m, self.wall):
                    self.send(out)
            for out in machine.tick(self.wall):
                self.send(out)
            self.wall += 0.1
            self.poll()
        raise AssertionError("mission transfer did not finish")

    def upload(self, items, mission_type: int = 0) -> int:
        """Upload items (mavlink.items.Item, item 0 = home for a mission) -> MISSION_ACK type."""
        from autopilot.mavlink.missionproto import Uploader
        return self.transfer(Uploader(items, mission_type=mission_type)).result

    def download(self, mission_type: int = 0):
        from autopilot.mavlink.missionproto import Downloader
        m = self.transfer(Downloader(mission_type=mission_type))
        assert m.result == mav.MAV_MISSION_ACCEPTED, m.error
        return m.items

    @property
    def origin(self):
        from autopilot.common.frames import GeoOrigin
        return GeoOrigin(*self.home)

    def item(self, command, x=None, y=None, alt=0.0, p1=0.0, p2=0.0, p3=0.0, p4=0.0, frame=6):
        """A mission item at ENU (x, y) (None: no location), alt above home; its seq is set
        by `mission`."""
        from autopilot.mavlink.items import Item
        lat = lon = 0
        if x is not None:
            la, lo = self.origin.to_latlon(x, y)
            lat, lon = int(round(la * 1e7)), int(round(lo * 1e7))
        return Item(0, frame, command, p1, p2, p3, p4, lat, lon, alt)

    def mission(self, *items):
        """Home + items, numbered."""
        from dataclasses import replace
        from autopilot.mavlink.items import home_item
        out = [home_item(self.origin)]
        for it in items:
            out.append(replace(it, seq=len(out)))
        return out

    def gcs_heartbeat(self):
        """One HEARTBEAT from the ground station (system 255, a GCS)."""
        self.send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                                mav.MAV_STATE_ACTIVE, 3))

    def step_with_heartbeats(self, seconds: float, period_s: float = 1.0):
        """Step sim time with the ground station's 1 Hz heartbeat."""
        n = int(round(period_s / 0.004))
        for _ in range(int(round(seconds / period_s))):
            self.gcs_heartbeat()
            self.step(n)

    def set_mode(self, name: str) -> int:
        from autopilot.mavlink.modes import MODE_NUMBERS
        return self.command(mav.MAV_CMD_DO_SET_MODE, 1, MODE_NUMBERS[name])

    def guided_takeoff(self, alt_m: float = 10.0, settle_s: float = 0.0):
        """GUIDED, arm, take off to alt_m and wait until there (+ settle_s)."""
        self.step(5)
        assert self.set_mode("GUIDED") == mav.MAV_RESULT_ACCEPTED
        assert self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
        assert self.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m) == mav.MAV_RESULT_ACCEPTED
        self.run_until(lambda: self.pos[2] > alt_m - 0.3, 30, f"the climb to {alt_m} m")
        if settle_s:
            self.step(int(settle_s / 0.004))

    def texts(self):
        """The STATUSTEXT lines received (after a poll; taken from the inbox), chunked
        ones (a common id, chunk_seq 0, 1, ...) joined again."""
        self.poll()
        out, parts = [], {}
        for m in self.take("STATUSTEXT"):
            cid = getattr(m, "id", 0)
            if not cid:
                out.append(m.text)
                continue
            if cid not in parts:
                parts[cid] = []
                out.append(parts[cid])
            parts[cid].append(m.text)
        return ["".join(x) if isinstance(x, list) else x for x in out]


def wpnav_speed(mps: float) -> float:
    """A WPNAV_SPEED value for mps in the table's unit (m/s today, ArduCopter's cm/s once
    the table speaks it: its range tells)."""
    return mps * 100.0 if Params.spec("WPNAV_SPEED").hi > 100 else mps
