"""One world for several simulators (issue 17, docs/contract.md §8 "One world"): the
sans-IO state of the world hub (`uqh-sitl world`, runner/worldhub.py) and the frames
its members (`uqh-sitl --world HOST:PORT`, runner/worldlink.py) exchange over TCP.

Every member is one simulator process flying one vehicle. It joins with its system id,
exchange period, body radius, home (lat, lon, alt) and group, and then reports its
truth position (its own ENU frame) at every exchange step k from 0 on. Step k of the
world is complete when every member still in it has reported k: then every member is
answered with the vehicle it touches at k, if any (the nearest other body closer in
3-D than the sum of the two radii) and where every other body is, in the member's own
frame. A member never reports k + 1 before its answer to k, so the world's members are
at equal simulated time, step for step (a barrier per exchange step).

- The world's frame is the first member's home; the others' homes are placed in it by
  latitude and longitude (GeoOrigin), their altitude difference added.
- A member that leaves (its simulator stopped: landed and done, crashed, killed) stays
  as a body where it was last: a parked vehicle or a wreck. It no longer holds the
  barrier.
- Members of one group are copies of one flight (a fleet flying one scenario file:
  they start on one spot); they are neither checked against each other nor shown to
  each other, only to and against the rest.
- Step 0 is held until the expected members have all joined, or until start() (the
  hub's join time-out): the world then goes on with those in it; a member joining a
  world past step 0 is refused.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

from autopilot.common.frames import GeoOrigin

V_MAX_MPS = 50.0         # no body moves faster (3-D; a fall from 120 m reaches 49 m/s): the leases' bound
LEASE_MAX_STEPS = 2500   # a lease's longest (10 s at 250 Hz), nothing else in reach
REFRESH_STEPS = 25       # a lease grown by this many steps is sent (and the others' positions with it)
MAGIC = b"UQHW"
VERSION = 1
# member -> hub: the join (then the group's UTF-8 bytes, GROUP_LEN long), then STEP frames
JOIN = struct.Struct("<4sBBHIddddH")   # magic, version, 0, sysid, dt_us, radius, lat, lon, alt, group length
STEP = struct.Struct("<Iddd")           # k, x_east, y_north, z_up (the member's own frame)
# hub -> member: the join's answer (then the message's bytes), then a REPLY per step
ACK = struct.Struct("<4sBH")            # magic, 1 accepted / 0 refused, message length
REPLY = struct.Struct("<IHdIH")         # k, touched sysid (0: none), its distance (m), lease end, bodies that follow
BODY = struct.Struct("<Hdddd")          # sysid, x_east, y_north, z_up (the receiver's frame), radius


@dataclass
class Member:
    sysid: int
    radius_m: float
    group: str
    offset: tuple            # its home in the world's frame (ENU m)
    pos: tuple | None = None  # its position at the last complete step, world frame
    r: int = -1              # the last step it reported
    live: bool = True
    ahead: list = field(default_factory=list)   # [(k, pos)] reported past the last complete step
    sent_until: int = -1     # the lease it holds: no contact possible up to this step


@dataclass(frozen=True)
class Answer:
    """What member `sysid` is told at step k."""
    k: int
    touched: int             # the system id of the body it touches at k (0: none)
    distance_m: float        # centre to centre (inf: none touched)
    free_until: int          # no contact is possible up to this step (the lease)
    bodies: tuple            # ((sysid, x, y, z, radius), ...) the others it sees at k, in its own frame

    def encode(self) -> bytes:
        return REPLY.pack(self.k, self.touched, self.distance_m, self.free_until, len(self.bodies)) + \
            b"".join(BODY.pack(*b) for b in self.bodies)


def encode_join(sysid: int, dt_us: int, radius_m: float, home, group: str = "") -> bytes:
    g = group.encode()
    return JOIN.pack(MAGIC, VERSION, 0, sysid, dt_us, radius_m, home[0], home[1], home[2], len(g)) + g


def decode_join(data: bytes):
    """(sysid, dt_us, radius_m, home, group, frame length), None while incomplete, or
    ValueError for bytes that are not a join."""
    if len(data) < JOIN.size:
        return None
    magic, version, _, sysid, dt_us, radius, lat, lon, alt, n = JOIN.unpack_from(data)
    if magic != MAGIC or version != VERSION:
        raise ValueError("not a uqh world member (bad magic or version)")
    if len(data) < JOIN.size + n:
        return None
    return sysid, dt_us, radius, (lat, lon, alt), data[JOIN.size:JOIN.size + n].decode(errors="replace"), \
        JOIN.size + n


def _checked(a: Member, b: Member) -> bool:
    return b is not a and b.pos is not None and not (a.group and b.group == a.group)


def contact(a: Member, others, reach_m: float = math.inf) -> tuple:
    """(sysid, distance) of the nearest body a touches, or (0, inf): the one closer,
    centre to centre in 3-D, than the sum of the radii; a's own group left out; and the
    least gap (distance less the radii) to any other body, or inf."""
    best, who, gap = math.inf, 0, math.inf
    ax, ay, az = a.pos
    for b in others:
        if not _checked(a, b):
            continue
        d = math.sqrt((b.pos[0] - ax) ** 2 + (b.pos[1] - ay) ** 2 + (b.pos[2] - az) ** 2)
        g = d - a.radius_m - b.radius_m
        if g < 0.0 and d < best:
            best, who = d, b.sysid
        gap = min(gap, g)
    return who, best, gap


class SharedWorld:
    """The hub's state: members by key (a connection), the steps, the answers.

    The check is exact at every step: step k is judged when every member still in the
    world has reported k, on their positions at k. Members need not wait for it: from a
    gap g between two bodies at step k, no contact is possible for g / (2 v_max dt)
    steps (each moves at most v_max), so each member holds a lease (Answer.free_until)
    and waits only once it reaches its end: members far apart run free, members near
    each other go step for step."""

    def __init__(self, expected: int, v_max_mps: float = V_MAX_MPS):
        self.expected = int(expected)
        self.v_max = float(v_max_mps)
        self.members: dict = {}
        self.dt_us: int | None = None
        self.origin: GeoOrigin | None = None
        self.started = False      # step 0 released: no more joins
        self.k = 0                # the step being gathered
        self.too_fast: dict = {}  # system id -> the first step it moved faster than v_max

    def join(self, key, sysid: int, dt_us: int, radius_m: float, home, group: str = "") -> None:
        """A new member at step 0; ValueError saying why it is refused."""
        if self.started:
            raise ValueError(f"the world is at step {self.k}: members join before it starts")
        if any(m.sysid == sysid for m in self.members.values()):
            raise ValueError(f"system {sysid} is in the world already (give each simulator its --instance)")
        if self.dt_us is not None and dt_us != self.dt_us:
            raise ValueError(f"exchange period {dt_us} us: the world steps every {self.dt_us} us")
        if not (radius_m >= 0 and math.isfinite(radius_m)):
            raise ValueError(f"body radius {radius_m}: expected a finite radius >= 0")
        if self.origin is None:
            self.origin = GeoOrigin(home[0], home[1], home[2])
            self.dt_us = dt_us
        x, y = self.origin.to_enu(home[0], home[1])
        self.members[key] = Member(sysid, float(radius_m), group, (x, y, home[2] - self.origin.alt_m))

    def start(self) -> list:
        """Go on with the members in the world (no more joins) -> the answers now due."""
        self.started = True
        return self._complete()

    def report(self, key, k: int, x: float, y: float, z: float) -> list:
        """Member key's position at step k -> [(key, Answer)] now due; ValueError for a
        step out of turn."""
        m = self.members[key]
        if k != m.r + 1:
            raise ValueError(f"system {m.sysid} reported step {k} after step {m.r}")
        if k > m.sent_until + 1:
            raise ValueError(f"system {m.sysid} reported step {k}: its lease ended at step {m.sent_until}")
        o = m.offset
        m.ahead.append((k, (x + o[0], y + o[1], z + o[2])))
        m.r = k
        return self._complete()

    def leave(self, key) -> list:
        """Member key is gone (its body stays where it was last) -> [(key, Answer)] now due."""
        m = self.members.get(key)
        if m is not None:
            m.live = False
        return self._complete()

    def live(self) -> list:
        return [m for m in self.members.values() if m.live]

    def _complete(self) -> list:
        out = []
        if not self.started and len(self.members) < self.expected:
            return out
        while True:
            live = [m for m in self.members.values() if m.live]
            if not live or any(m.r < self.k for m in live):
                return out
            self.started = True
            out += self._judge(self.k)
            self.k += 1

    def _judge(self, j: int) -> list:
        members = list(self.members.values())
        step_m = self.v_max * self.dt_us / 1e6
        for m in members:                 # everyone's position at j (one gone: where it was last)
            while m.ahead and m.ahead[0][0] <= j:
                before, m.pos = m.pos, m.ahead.pop(0)[1]
                if before is not None and math.dist(before, m.pos) > step_m and m.sysid not in self.too_fast:
                    self.too_fast[m.sysid] = j       # the leases' bound broken: a contact may be missed
        per_step = 2.0 * step_m
        out = []
        for key, m in self.members.items():
            if not m.live:
                continue
            who, d, gap = contact(m, members)
            until = j + (LEASE_MAX_STEPS if gap == math.inf else min(LEASE_MAX_STEPS, max(0, int(gap / per_step))))
            # told: a contact; a member at the end of its lease (it waits); a lease grown by REFRESH
            if not who and m.sent_until >= m.r and until < m.sent_until + REFRESH_STEPS:
                continue
            m.sent_until = max(m.sent_until, until)
            o = m.offset
            bodies = tuple((b.sysid, b.pos[0] - o[0], b.pos[1] - o[1], b.pos[2] - o[2], b.radius_m)
                           for b in members if _checked(m, b))
            out.append((key, Answer(j, who, d, m.sent_until, bodies)))
        return out


def decode_answer(data: bytes):
    """(Answer, frame length) from the start of data, or None while incomplete."""
    if len(data) < REPLY.size:
        return None
    k, who, d, until, n = REPLY.unpack_from(data)
    end = REPLY.size + n * BODY.size
    if len(data) < end:
        return None
    bodies = tuple(BODY.unpack_from(data, REPLY.size + i * BODY.size) for i in range(n))
    return Answer(k, who, d, until, bodies), end
