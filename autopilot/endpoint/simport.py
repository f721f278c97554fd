"""The simulator port, sans-IO (docs/contract.md §3): a sensor datagram in, the
actuator datagram that answers it out.

- The flight stack is stepped once per new sensor step (with the step's IMU and, when
  it comes, battery sample first); a repeated step (the simulator waiting, or held at
  step 0) gets the same answer with the current armed state, without stepping again.
- A step whose values are not finite or out of the link's ranges is not flown: it is
  answered with the last commands and counted (`stats["rejected"]`).
- Only the simulator the port is bound to is heard: an explicit address, or the first
  peer that sends a valid sensor step; it may be replaced only after it has been
  silent for REBIND_S. Anyone else's datagrams, GPS_GLOBAL_ORIGIN included, are counted
  (`stats["strangers"]`) and dropped.
- A step older than the last one (a duplicate or a reordered datagram) is dropped; a
  simulator that restarts (its step 0 arriving RESTART_AFTER times in a row, as an
  unanswered simulator re-sends it) starts a new timeline. (A late copy of any other
  step can never be mistaken for a restart, whatever the sim-time speed.)
"""
from __future__ import annotations

from ..mavlink.proximity import scan_from_message
from ..mavlink.simlink import ID_BATT, FastCodec, StepDecoder, by_id, step_time_us

SIM = "sim"          # the peer name when the caller has no addresses (tests)
REBIND_S = 2.0       # wall seconds of silence after which another simulator may bind
RESTART_AFTER = 5    # step 0 this many times in a row, after later steps: the simulator restarted


class SimPort:
    def __init__(self, flight, server, sysid: int, parse_other, peer=None):
        self.flight = flight
        self.server = server
        self.codec = FastCodec(sysid, 1)
        self.parse_other = parse_other   # bytes -> [pymavlink messages] (heartbeat, origin)
        self.decoder = StepDecoder()
        self.peer = peer                 # the bound simulator (None: the first valid one)
        self.fixed = peer is not None
        self._heard = None               # wall time the bound simulator was last heard
        self._last_t = None
        self._last_pwm = (0.0, 0.0, 0.0, 0.0)
        self._older = 0
        self.stepped = False
        self.sim_time_us = 0             # the last step flown (us of sim time)
        self.stats = {"steps": 0, "repeats": 0, "rejected": 0, "predicted": 0, "incomplete": 0,
                      "strangers": 0, "stale": 0, "restarts": 0, "battery_rejected": 0}

    def _bound(self, peer, now: float) -> bool:
        if peer == self.peer:
            return True
        if self.peer is None or (not self.fixed and (self._heard is None or now - self._heard > REBIND_S)):
            return None          # may bind, if this datagram holds a valid step
        return False

    def receive(self, data: bytes, peer=SIM, now: float = 0.0):
        """-> the answer's bytes, or None (nothing to answer). `peer` is the sender's
        address, `now` the wall clock (s), for the binding."""
        self.stepped = False
        bound = self._bound(peer, now)
        if bound is False:
            self.stats["strangers"] += 1
            return None
        fast, rest = FastCodec.split(data)
        msgs = by_id(fast)
        t_us = step_time_us(msgs)
        if bound is None:
            if t_us is None:
                self.stats["strangers"] += 1
                return None
            if self.peer is not None:           # the old simulator fell silent: a new one
                self._new_timeline()
            self.peer = peer
        self._heard = now
        prx = self._others(rest) if rest else None
        if t_us is None:
            if fast:
                self.stats["incomplete"] += 1
            return None
        last = self._last_t
        if last is not None and t_us < last:
            self._older = self._older + 1 if t_us == 0 else 0
            if self._older < RESTART_AFTER:
                self.stats["stale"] += 1
                return None
            self._new_timeline()
        elif t_us == last:
            self.stats["repeats"] += 1
            return self.codec.actuators(t_us, self._last_pwm, self.flight.armed)
        self._older = 0
        if prx is not None:
            self.flight.set_proximity(scan_from_message(prx, t_us / 1e6))
        m, imu, batt = self.decoder.step(t_us, msgs)
        if batt is not None:
            self.flight.set_battery(batt)
        elif ID_BATT in msgs:
            self.stats["battery_rejected"] += 1
        if m is None:
            self.stats["rejected"] += 1
            return self.codec.actuators(t_us, self._last_pwm, self.flight.armed)
        if imu is not None:
            self.flight.set_imu(imu)
        self._last_pwm = self.flight.step(m)
        self.server.on_measurement(m)
        self._last_t = t_us
        self.sim_time_us = t_us
        self.stepped = True
        self.stats["steps"] += 1
        if not m.pos_valid:
            self.stats["predicted"] += 1
        return self.codec.actuators(t_us, self._last_pwm, self.flight.armed)

    def _others(self, rest: bytes):
        """The datagram's other messages: the origin set; -> its OBSTACLE_DISTANCE (the
        simulator's rangefinder, taken with the step it came with) or None."""
        prx = None
        for msg in self.parse_other(rest):
            if msg.get_type() == "GPS_GLOBAL_ORIGIN":
                self.server.set_origin(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
            elif msg.get_type() == "OBSTACLE_DISTANCE":
                prx = msg
        return prx

    def _new_timeline(self) -> None:
        self.stats["restarts"] += self._last_t is not None
        self._last_t = None
        self._older = 0
        self.decoder.reset()
