"""The safety layer under the planner (ArduCopter's AC_Avoid, simple avoidance;
docs/architecture.md "The safety layer").

Every control step the horizontal velocity demand, whatever asked for it (the leg
follower, position hold, GUIDED velocity), is limited so that the vehicle can stop
before it comes within `margin_m` of any obstacle it knows: the true outlines of the
exclusion fences now, shapes added at run time (sensed obstacles) later. Per nearby
edge (a circle: its nearest point) the speed towards the edge's closest point is
limited to the speed from which the vehicle stops, after `reaction_s` at that speed
and braking at `accel_mps2`, at the margin (Eq. S1, `stop_speed`). SLIDE removes only
the excess component towards the boundary, STOP scales the whole demand. The
measured velocity counts too: a vehicle closing faster than allowed (the loop lags
its demand, a gust) is asked for correspondingly less, so the loop brakes harder
(Eq. S2). Inside the margin only outward motion is let through.

An edge constrains only when the vehicle's straight stopping path (along the demand or
the measured velocity) comes within the margin (+ `gate_m`) of it, or the vehicle is
already that close: a vehicle flying past a corner is not slowed for it (the closest-
point rule alone would slow every flight that passes an obstacle at the planner's
5 m; ArduCopter's does).

Plain floats (250 Hz). Prefilters keep the steps that cannot be limited cheap, each an
exact far-away test (a lower bound of a distance against the threshold the full test
uses, with FAR_EPS_M to spare for rounding, so they skip only what the full test skips:
tests/test_safety.py checks the layer against itself without them): the bounding
boxes; the clear window (both stopping paths farther than the reach from every
outline: no edge can pass the gate; worked out at one step, it holds while the paths'
ends stay within the slack of where they were, as a segment moves no more than its
ends); an edge's line farther than the reach; a stopping path wholly beyond an edge's end.
Sans-IO: obstacles in, velocities in, a velocity and events out.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from ..common.events import SafetyLimited
from ..common.frames import tilt_accel_enu
from ..common.geometry import Circle, point_in_polygon


STOP_MIN_COS = 0.25     # STOP plans with at least this share of its braking towards a boundary
FAR_EPS_M = 1e-6        # the prefilters' allowance for rounding (m): far more than the errors
WINDOW_MIN_M = 0.05     # a clear window with less slack than this is not kept (m) ...
WINDOW_RETRY_STEPS = 8  # ... and not sought again for this many steps (the full test meanwhile)


class Behaviour(enum.IntEnum):
    """AVOID_BEHAVE, as ArduCopter's."""
    SLIDE = 0
    STOP = 1


@dataclass(frozen=True)
class SafetyConfig:
    enable: bool = True              # AVOID_ENABLE bit 0 (fence)
    margin_m: float = 2.0            # AVOID_MARGIN
    behave: Behaviour = Behaviour.SLIDE
    accel_mps2: float = 5.0          # AVOID_ACCEL_MAX: the braking the limit plans with
    reaction_s: float = 0.35         # the velocity loop's lag, flown at the current speed
    gate_m: float = 1.0              # a stopping path this close to the margin engages
    overspeed_gain: float = 1.0      # Eq. S2: demand less by this x the measured excess
    accel_lead_s: float = 0.3        # Eq. S2: the closing speed this far ahead (tilt lag)
    text_interval_s: float = 5.0     # STATUSTEXT at most this often


def stop_speed(s_m: float, accel_mps2: float, reaction_s: float) -> float:
    """Eq. S1: the speed v from which the vehicle stops within s_m, reacting for
    reaction_s at v then braking at accel_mps2: v t_r + v^2 / (2 a) = s. 0 for s <= 0."""
    if s_m <= 0.0:
        return 0.0
    a, tr = accel_mps2, reaction_s
    return a * (math.sqrt(tr * tr + 2.0 * s_m / a) - tr)


def stopping_distance(v_mps: float, accel_mps2: float, reaction_s: float) -> float:
    """The inverse of Eq. S1: distance flown to a stop from v_mps."""
    return v_mps * reaction_s + v_mps * v_mps / (2.0 * accel_mps2)


def _seg_point_d2(px, py, ax, ay, dx, dy, L2):
    """Squared distance from p to the segment a + t d, t in [0, 1] (L2 = |d|^2)."""
    t = 0.0 if L2 == 0.0 else ((px - ax) * dx + (py - ay) * dy) / L2
    t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
    ex, ey = px - ax - t * dx, py - ay - t * dy
    return ex * ex + ey * ey


def _seg_seg_dist(px, py, qx, qy, ax, ay, bx, by) -> float:
    """Distance between the segments p-q and a-b (0 when they cross)."""
    ux, uy = qx - px, qy - py
    wx, wy = bx - ax, by - ay
    d1 = ux * (ay - py) - uy * (ax - px)
    d2 = ux * (by - py) - uy * (bx - px)
    d3 = wx * (py - ay) - wy * (px - ax)
    d4 = wx * (qy - ay) - wy * (qx - ax)
    if d1 * d2 < 0.0 and d3 * d4 < 0.0:
        return 0.0
    Lu, Lw = ux * ux + uy * uy, wx * wx + wy * wy
    return math.sqrt(min(_seg_point_d2(px, py, ax, ay, wx, wy, Lw), _seg_point_d2(qx, qy, ax, ay, wx, wy, Lw),
                         _seg_point_d2(ax, ay, px, py, ux, uy, Lu), _seg_point_d2(bx, by, px, py, ux, uy, Lu)))


def _beyond_edge_end(px, py, qx, qy, ax, ay, wx, wy, L, reach) -> bool:
    """Whether the segment p-q lies wholly beyond one end of the edge a + t w (|w| = L),
    along the edge, by more than reach (+ FAR_EPS_M): then it is farther than reach from
    the edge (the gate's cheap case; _seg_seg_dist is the exact one)."""
    lim = (reach + FAR_EPS_M) * L            # along-edge coordinates scaled by L
    sp = (px - ax) * wx + (py - ay) * wy
    sq = (qx - ax) * wx + (qy - ay) * wy
    if sp < -lim and sq < -lim:
        return True
    lim += L * L
    return sp > lim and sq > lim


def _paths_clearance(shapes, x, y, pdx, pdy, pmx, pmy, D) -> float:
    """The distance from the two stopping paths (the segments p-pd and p-pm, of length
    D at most) to the nearest outline (a circle's disc; a polygon's edges). A shape whose
    bounding box is farther from p than the nearest so far plus D cannot be nearer: skipped."""
    best = math.inf
    for sh in shapes:
        x0, y0, x1, y1 = sh.bbox
        ddx = x0 - x if x < x0 else (x - x1 if x > x1 else 0.0)
        ddy = y0 - y if y < y0 else (y - y1 if y > y1 else 0.0)
        if math.hypot(ddx, ddy) - D >= best:
            continue
        c = sh.circle
        if c is not None:
            cx, cy, r = c
            d = math.sqrt(min(_seg_point_d2(cx, cy, x, y, pdx - x, pdy - y, (pdx - x) ** 2 + (pdy - y) ** 2),
                              _seg_point_d2(cx, cy, x, y, pmx - x, pmy - y, (pmx - x) ** 2 + (pmy - y) ** 2))) - r
            if d < best:
                best = d
            continue
        for e0x, e0y, e1x, e1y, *_ in sh.edges:
            d = min(_seg_seg_dist(x, y, pdx, pdy, e0x, e0y, e1x, e1y),
                    _seg_seg_dist(x, y, pmx, pmy, e0x, e0y, e1x, e1y))
            if d < best:
                best = d
    return best


class _Shape:
    """An obstacle, prepared: its edges (polygon: ends, outward unit normal, the
    normal's offset, the edge vector w, |w|^2 and |w|) or centre and radius (circle),
    and its bounding box for the prefilter."""
    __slots__ = ("edges", "verts", "circle", "bbox")

    def __init__(self, shape):
        if isinstance(shape, Circle):
            (cx, cy), r = shape.center, shape.radius
            self.circle = (float(cx), float(cy), float(r))
            self.edges = ()
            self.verts = ()
            self.bbox = (cx - r, cy - r, cx + r, cy + r)
        else:
            v = [(float(x), float(y)) for x, y in shape.vertices]
            n = len(v)
            area2 = sum(v[i][0] * v[(i + 1) % n][1] - v[(i + 1) % n][0] * v[i][1] for i in range(n))
            turn = 1.0 if area2 > 0.0 else -1.0      # CCW: the outside is on the right
            self.circle = None
            self.verts = tuple(v)
            edges = []
            for i in range(n):
                (ax, ay), (bx, by) = v[i], v[(i + 1) % n]
                L = math.hypot(bx - ax, by - ay)
                if L == 0.0:
                    continue
                nx, ny = turn * (by - ay) / L, -turn * (bx - ax) / L
                wx, wy = bx - ax, by - ay
                edges.append((ax, ay, bx, by, nx, ny, nx * ax + ny * ay, wx, wy, wx * wx + wy * wy, L))
            self.edges = tuple(edges)
            xs, ys = [p[0] for p in v], [p[1] for p in v]
            self.bbox = (min(xs), min(ys), max(xs), max(ys))


class SafetyLayer:
    def __init__(self, cfg: SafetyConfig | None = None, obstacles=()):
        self.cfg = cfg or SafetyConfig()
        self._shapes: list[_Shape] = []
        self._bbox = (math.inf, math.inf, -math.inf, -math.inf)   # of all the shapes
        self._att = (0.0, 0.0, 0.0)
        self._acc = None
        self.prefilter = True        # the exact far-away tests (False: the full test every step)
        self.set_obstacles(obstacles)
        self.acting = False          # the last step changed the demand
        self.acted_t = -math.inf     # when it last did (telemetry holds the flag a while)
        self.clearance_m = math.inf  # distance to the nearest edge considered (m)
        self.events: list = []
        self._next_text = -math.inf

    def configure(self, cfg: SafetyConfig) -> None:
        self.cfg = cfg

    def set_obstacles(self, shapes) -> None:
        """The obstacles known (Polygon / Circle, ENU, true outlines), replacing all."""
        self._shapes = []
        self._bbox = (math.inf, math.inf, -math.inf, -math.inf)
        self._window = None
        self._retry = 0
        for s in shapes:
            self.add_obstacle(s)

    def add_obstacle(self, shape) -> None:
        """One more obstacle (e.g. sensed), at run time."""
        sh = _Shape(shape)
        self._shapes.append(sh)
        self._window = None   # the clear window: (x, y, pdx, pdy, pmx, pmy, slack^2), or None
        self._retry = 0       # steps until a window is sought again
        b, c = self._bbox, sh.bbox
        self._bbox = (min(b[0], c[0]), min(b[1], c[1]), max(b[2], c[2]), max(b[3], c[3]))

    @property
    def n_obstacles(self) -> int:
        return len(self._shapes)

    def limit(self, t: float, x: float, y: float, vx: float, vy: float, vdx: float, vdy: float,
              phi: float = 0.0, theta: float = 0.0, psi: float = 0.0):
        """Position (x, y), measured velocity (vx, vy), demand (vdx, vdy), ENU, and
        the attitude (Eq. 1: its tilt's acceleration, worked out only when an edge is
        near) -> the demand limited (vdx, vdy). Sets `acting`; an event while it acts,
        at most every text_interval_s."""
        cfg = self.cfg
        self.acting = False
        self.clearance_m = math.inf
        if not cfg.enable or not self._shapes:
            return vdx, vdy
        a, tr, m = cfg.accel_mps2, cfg.reaction_s, cfg.margin_m
        vd = math.hypot(vdx, vdy)
        vm = math.hypot(vx, vy)
        # the stopping paths along the demand and along the measured velocity
        # (stopping_distance's expression written out: two calls less at 250 Hz)
        a2 = 2.0 * a
        Dd = vd * tr + vd * vd / a2
        Dm = vm * tr + vm * vm / a2
        reach = m + cfg.gate_m
        R = reach + (Dd if Dd > Dm else Dm)        # nothing farther can constrain
        x0, y0, x1, y1 = self._bbox
        if x < x0 - R or x > x1 + R or y < y0 - R or y > y1 + R:
            return vdx, vdy                        # far from everything: one test
        pdx, pdy = (x + vdx / vd * Dd, y + vdy / vd * Dd) if vd > 1e-9 else (x, y)
        pmx, pmy = (x + vx / vm * Dm, y + vy / vm * Dm) if vm > 1e-9 else (x, y)
        if self.prefilter:
            # the clear window (_clear; its test written out here: one call less at 250 Hz)
            w = self._window
            if w is not None:
                s2 = w[6]
                ex, ey = x - w[0], y - w[1]
                if ex * ex + ey * ey < s2:
                    ex, ey = pdx - w[2], pdy - w[3]
                    if ex * ex + ey * ey < s2:
                        ex, ey = pmx - w[4], pmy - w[5]
                        if ex * ex + ey * ey < s2:
                            return vdx, vdy        # both stopping paths clear of everything
            if self._clear(x, y, pdx, pdy, pmx, pmy, reach, R - reach):
                return vdx, vdy
        self._att = (phi, theta, psi)
        self._acc = None
        ox, oy = vdx, vdy
        slide = cfg.behave == Behaviour.SLIDE
        vdx, vdy = self._limit_near(x, y, vx, vy, vdx, vdy, pdx, pdy, pmx, pmy, reach, R, slide)
        ch = abs(vdx - ox) + abs(vdy - oy)
        self.acting = ch > 1e-3
        if self.acting:
            self.acted_t = t
        if self.acting and t >= self._next_text:
            self._next_text = t + cfg.text_interval_s
            self.events.append(SafetyLimited(slide, math.hypot(ox, oy), math.hypot(vdx, vdy),
                                             self.clearance_m - m))
        return vdx, vdy

    def _limit_near(self, x, y, vx, vy, vdx, vdy, pdx, pdy, pmx, pmy, reach, R, slide):
        """limit's phase with an outline near (within R, the gates not clear): the demand
        constrained by each boundary whose stopping paths come within reach."""
        ox, oy = vdx, vdy
        R_far = R + FAR_EPS_M
        # sliding off one edge can push into another (a concave corner): a second pass
        for _pass in (0, 1) if slide else (0,):
            for sh in self._shapes:
                x0, y0, x1, y1 = sh.bbox
                ddx = x0 - x if x < x0 else (x - x1 if x > x1 else 0.0)
                ddy = y0 - y if y < y0 else (y - y1 if y > y1 else 0.0)
                if ddx > R or ddy > R or ddx * ddx + ddy * ddy > R * R:
                    continue
                c = sh.circle
                if c is not None:
                    cx, cy, r = c
                    ex, ey = x - cx, y - cy
                    dc = math.hypot(ex, ey)
                    if dc < 1e-9:
                        continue
                    d = dc - r
                    nx, ny = ex / dc, ey / dc
                    if d > reach:
                        if min(math.sqrt(_seg_point_d2(cx, cy, x, y, pdx - x, pdy - y, (pdx - x) ** 2 + (pdy - y) ** 2)),
                               math.sqrt(_seg_point_d2(cx, cy, x, y, pmx - x, pmy - y, (pmx - x) ** 2 + (pmy - y) ** 2))) - r > reach:
                            continue
                    vdx, vdy = self._constrain(d, nx, ny, vx, vy, vdx, vdy, slide)
                    continue
                # inside the outline itself (a collision already): every edge, out the
                # nearest way
                inside = (ddx == 0.0 and ddy == 0.0) and point_in_polygon(x, y, sh.verts)
                vdx, vdy = self._limit_edges(sh, inside, x, y, vx, vy, vdx, vdy, pdx, pdy, pmx, pmy, reach, R, R_far,
                                             slide)
            if vdx == ox and vdy == oy:
                break                # nothing limited: the second pass would not either
        return vdx, vdy

    def _limit_edges(self, sh, inside, x, y, vx, vy, vdx, vdy, pdx, pdy, pmx, pmy, reach, R, R_far, slide):
        """A polygon's edges near: outside it, an edge facing away is never touched first
        (its ends belong to edges facing the vehicle)."""
        pre = self.prefilter
        for e0x, e0y, e1x, e1y, enx, eny, ec, wx, wy, L2, L in sh.edges:
            h = enx * x + eny * y - ec           # height over the edge's line
            if h < 0.0 and not inside:
                continue
            if pre and h > R_far:
                continue                         # the edge is farther than its line
            tt = ((x - e0x) * wx + (y - e0y) * wy) / L2
            tt = 0.0 if tt < 0.0 else (1.0 if tt > 1.0 else tt)
            qx, qy = e0x + tt * wx, e0y + tt * wy
            ex, ey = x - qx, y - qy
            d = math.hypot(ex, ey)
            if d > R:
                continue
            if d > reach:
                # the gate: both stopping paths stay farther than reach from the
                # edge's line (cheap: both ends are), or from the edge itself
                far = h > reach
                if (far and enx * pdx + eny * pdy - ec > reach or
                        pre and _beyond_edge_end(x, y, pdx, pdy, e0x, e0y, wx, wy, L, reach) or
                        _seg_seg_dist(x, y, pdx, pdy, e0x, e0y, e1x, e1y) > reach) and \
                        (far and enx * pmx + eny * pmy - ec > reach or
                         pre and _beyond_edge_end(x, y, pmx, pmy, e0x, e0y, wx, wy, L, reach) or
                         _seg_seg_dist(x, y, pmx, pmy, e0x, e0y, e1x, e1y) > reach):
                    continue
            if d < 1e-9:
                continue
            nx, ny = ex / d, ey / d
            if inside:
                nx, ny, d = -nx, -ny, -d
            vdx, vdy = self._constrain(d, nx, ny, vx, vy, vdx, vdy, slide)
        return vdx, vdy

    def _clear(self, x, y, pdx, pdy, pmx, pmy, reach, D) -> bool:
        """Whether both stopping paths are farther than reach (+ FAR_EPS_M) from every
        outline: then every edge fails the gate (or is farther than R), and nothing is
        limited. Within the window kept (each end within its slack of where it was)
        without a distance worked out; else the window is sought afresh, not more
        often than every WINDOW_RETRY_STEPS while none with WINDOW_MIN_M of slack is found."""
        w = self._window
        if w is not None:
            s2 = w[6]
            ax, ay = x - w[0], y - w[1]
            bx, by = pdx - w[2], pdy - w[3]
            cx, cy = pmx - w[4], pmy - w[5]
            if ax * ax + ay * ay < s2 and bx * bx + by * by < s2 and cx * cx + cy * cy < s2:
                return True
            self._window = None
        if self._retry > 0:
            self._retry -= 1
            return False
        slack = _paths_clearance(self._shapes, x, y, pdx, pdy, pmx, pmy, D) - reach - FAR_EPS_M
        if not slack > WINDOW_MIN_M:
            self._retry = WINDOW_RETRY_STEPS
            return False
        self._window = (x, y, pdx, pdy, pmx, pmy, slack * slack)
        return True

    def _constrain(self, d, nx, ny, vx, vy, vdx, vdy, slide):
        """One boundary at distance d, outward normal n: the demand's speed towards it
        limited by Eq. S1 less Eq. S2's overspeed term."""
        cfg = self.cfg
        if d < self.clearance_m:
            self.clearance_m = d
        u = -(vdx * nx + vdy * ny)       # demanded speed towards it
        a = cfg.accel_mps2
        if not slide and u > 0.0:
            # STOP brakes the whole velocity, along it: towards the boundary only the
            # cosine of the approach's angle of the braking counts (an oblique approach
            # at 17 m/s went 1.5 m into the margin planned with the whole of it)
            vd = math.hypot(vdx, vdy)
            vm = math.hypot(vx, vy)
            c = min(u / vd if vd > 1e-9 else 1.0, -(vx * nx + vy * ny) / vm if vm > 1.0 else 1.0)
            a *= c if c > STOP_MIN_COS else STOP_MIN_COS
        v_allow = stop_speed(d - cfg.margin_m, a, cfg.reaction_s)
        # the measured closing speed, and where the tilt is taking it: a vehicle still
        # accelerating towards the boundary keeps doing so until its tilt reverses
        w = -(vx * nx + vy * ny)
        if self._acc is None:
            self._acc = tilt_accel_enu(*self._att)
        ax, ay = self._acc
        a_in = -(ax * nx + ay * ny)
        if a_in > 0.0:
            w += a_in * cfg.accel_lead_s
        u_lim = v_allow - cfg.overspeed_gain * (w - v_allow) if w > v_allow else v_allow   # Eq. S2
        if u <= u_lim:
            return vdx, vdy
        if slide:
            k = u - u_lim                # remove the excess towards the boundary only
            return vdx + k * nx, vdy + k * ny
        if u_lim >= 0.0:
            s = u_lim / u                # scale the whole demand
            return vdx * s, vdy * s
        return -u_lim * nx, -u_lim * ny  # closing too fast: back off along the normal
