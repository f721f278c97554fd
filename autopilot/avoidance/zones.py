"""Safety zones (paper section IV, docs/paper.md §3): the obstacles inflated by the
safety radius into convex zones (a concave polygon part by part), the outside of the
inclusion fences grown by the fence margin, corridors too narrow to fly closed by
bridges, and the queries the planner asks of them: inside, segment blocked, blocked
stretches of a leg, the nearest safe point, the paper's Eq. 13 side, the shortest route
on a side (visibility graph).
"""
from __future__ import annotations

import math

import numpy as np

from ..common.frames import wrap_pi
from ..common.geometry import (CIRCLE_SIDES, CORNER_STEP_RAD, TOL, Circle, ConvexSet, circle_polygon,
                               closest_on_segment, convex_hull, convex_parts, inflate_convex, inflate_parts,
                               segments_cross)
from .visgraph import VisibilityGraph


def clip_segment(ax, ay, bx, by, poly_N, poly_d, valid, tol=TOL):
    """Cyrus-Beck: parameter interval (t0, t1) of segment a->b strictly inside the
    convex polygon given by normals/offsets, or None."""
    dx, dy = bx - ax, by - ay
    t0, t1 = 0.0, 1.0
    for (nx, ny), d, ok in zip(poly_N, poly_d, valid):
        if not ok:
            continue
        num = d - tol - (nx * ax + ny * ay)
        den = nx * dx + ny * dy
        if den == 0.0:
            if num < 0.0:
                return None
            continue
        t = num / den
        if den > 0.0:
            t1 = min(t1, t)
        else:
            t0 = max(t0, t)
        if t0 >= t1:
            return None
    return t0, t1


def _closest_on(p, poly):
    """Closest point to p on the boundary of a polygon, and its distance."""
    n = len(poly)
    q = min((closest_on_segment(p[0], p[1], *poly[i], *poly[(i + 1) % n]) for i in range(n)),
            key=lambda c: math.dist(p, c))
    return q, math.dist(p, q)


def _grown_vertices(cs: ConvexSet, z: int, g: float):
    """Vertices of convex polygon z with every edge pushed out by g."""
    m = cs.valid[z]
    N = cs.N[z][m]
    d = cs.d[z][m] + g
    n = len(N)
    out = []
    for i in range(n):
        (a1, b1), c1 = N[i - 1], d[i - 1]
        (a2, b2), c2 = N[i], d[i]
        den = a1 * b2 - a2 * b1
        if abs(den) < 1e-12:
            p = cs.polygons[z][i]
            out.append((p[0] + g * a2, p[1] + g * b2))
        else:
            out.append(((c1 * b2 - c2 * b1) / den, (a1 * c2 - a2 * c1) / den))
    return out


def overlap_components(cs: ConvexSet) -> list[int]:
    """The connected component of each polygon, polygons that overlap (or touch)
    being connected."""
    n = len(cs)
    parent = list(range(n))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a
    bb = cs.bbox
    for i in range(n):
        for j in range(i + 1, n):
            if (bb[i, 0] > bb[j, 2] or bb[j, 0] > bb[i, 2] or bb[i, 1] > bb[j, 3] or bb[j, 1] > bb[i, 3]):
                continue
            if find(i) == find(j):
                continue
            A, B = cs.polygons[i], cs.polygons[j]
            hit = bool(cs.inside(A, -1e-6)[:, j].any() or cs.inside(B, -1e-6)[:, i].any())
            if not hit:
                mask = np.ones((len(A), n), dtype=bool)
                mask[:, j] = False
                hit = bool(cs.segments_blocked(A, np.roll(A, -1, axis=0), tol=-1e-6, ignore=mask).any())
            if hit:
                parent[find(i)] = find(j)
    return [find(i) for i in range(n)]


def gap_bridges(zones, gap: float, owner=None, open_=None):
    """Convex 'bridges' closing corridors narrower than `gap` between zones of
    different groups (zones that overlap, directly or through others, are one group):
    the hull of each zone's vertices within `gap` of the other and their closest points
    there. A corridor that narrow cannot be flown at speed; a notch of one group is
    left open (a waypoint's nearest safe point may lie in it). open_: per zone, True
    where a corridor beside it is never closed (None: none is)."""
    if gap <= 0.0 or len(zones) < 2:
        return []
    cs = ConvexSet(zones)
    bb = cs.bbox
    comp = overlap_components(cs)
    out = []
    for i in range(len(zones)):
        for j in range(i + 1, len(zones)):
            if comp[i] == comp[j]:
                continue   # one group already (parts of one obstacle, overlapping zones)
            if open_ is not None and (open_[i] or open_[j]):
                continue
            if (bb[i, 0] > bb[j, 2] + gap or bb[j, 0] > bb[i, 2] + gap or
                    bb[i, 1] > bb[j, 3] + gap or bb[j, 1] > bb[i, 3] + gap):
                continue
            A, B = zones[i], zones[j]
            pts = []
            for P, Q in ((A, B), (B, A)):
                for v in P:
                    q, d = _closest_on(v, Q)
                    if d < gap:
                        pts += [tuple(v), q]
            if not pts:
                continue
            if cs.inside(pts, 1e-6)[:, [i, j]].any():
                continue  # the zones overlap: already one obstacle
            hull = convex_hull(pts)
            area2 = sum(hull[k][0] * hull[(k + 1) % len(hull)][1] - hull[(k + 1) % len(hull)][0] * hull[k][1]
                        for k in range(len(hull))) if len(hull) >= 3 else 0.0
            if area2 < 1e-3:
                # corner against corner or edge: a thin plate along the closing segment
                (ax, ay), (bx, by) = hull[0], hull[-1]
                L = math.hypot(bx - ax, by - ay) or 1.0
                nx, ny = -(by - ay) / L * 0.1, (bx - ax) / L * 0.1
                hull = convex_hull([(ax + nx, ay + ny), (bx + nx, by + ny), (bx - nx, by - ny), (ax - nx, ay - ny)])
            # grown a little so it overlaps both zones: no zero-width seam to slide along
            out.append(inflate_convex(hull, 0.05))
    return out


MAX_EXITS_TRIED = 64      # nearest_safe: exits tried for a route (a pocket has many edges)
FENCE_DEPTH_M = 1000.0   # how far beyond an inclusion fence its outside is an obstacle
FENCE, BRIDGE = -1, -2   # owners of zones that are not an obstacle's


def fence_outside(shape, margin_m: float, circle_sides: int = CIRCLE_SIDES,
                  corner_step: float = CORNER_STEP_RAD):
    """The outside of an inclusion fence (Polygon or Circle) grown inwards by margin_m,
    as convex pieces: a wide slab beyond each edge of the fence's hull and the pockets
    of a concave polygon, each inflated by the margin. A circle is its inscribed
    polygon, so the route stays margin_m inside the true circle."""
    if isinstance(shape, Circle):
        R = shape.radius
        hull = circle_polygon(shape.center, R * math.cos(math.pi / circle_sides), circle_sides)
        pockets = []
    else:
        verts = [tuple(map(float, v)) for v in shape.vertices]
        if sum(verts[i][0] * verts[(i + 1) % len(verts)][1] - verts[(i + 1) % len(verts)][0] * verts[i][1]
               for i in range(len(verts))) < 0:
            verts.reverse()
        hull = convex_hull(verts)
        pockets = []
        pos = {v: k for k, v in enumerate(verts)}
        n = len(verts)
        for i in range(len(hull)):
            a, b = pos.get(hull[i]), pos.get(hull[(i + 1) % len(hull)])
            if a is None or b is None or (a + 1) % n == b:
                continue
            chain = [verts[(a + k) % n] for k in range((b - a) % n + 1)]
            if len(chain) >= 3:
                pockets += convex_parts(chain)
    pieces = []
    D = FENCE_DEPTH_M
    for i in range(len(hull)):
        (ax, ay), (bx, by) = hull[i], hull[(i + 1) % len(hull)]
        L = math.hypot(bx - ax, by - ay)
        if L < 1e-9:
            continue
        ux, uy = (bx - ax) / L, (by - ay) / L
        nx, ny = uy, -ux                      # outward (CCW hull)
        pieces.append(convex_hull([(ax - D * ux, ay - D * uy), (bx + D * ux, by + D * uy),
                                   (bx + D * ux + D * nx, by + D * uy + D * ny),
                                   (ax - D * ux + D * nx, ay - D * uy + D * ny)]))
    pieces += [convex_hull(p) for p in pockets if len(p) >= 3]
    return [inflate_convex(p, margin_m, corner_step) if margin_m > 0 else p for p in pieces]


def _cut(free: list, t0: float, t1: float) -> list:
    """The free parts [(a, b), ...] of an edge (its parameter 0..1) less (t0, t1)."""
    nxt = []
    for a, b in free:
        if t1 <= a or t0 >= b:
            nxt.append((a, b))
            continue
        if t0 > a:
            nxt.append((a, t0))
        if t1 < b:
            nxt.append((t1, b))
    return nxt


class SafetyZones:
    """obstacles: exclusion Polygons/Circles, inflated by margin_m; inclusion: fence
    shapes the flight must stay margin of the fence (fence_margin_m) inside; gap_m:
    corridors narrower than this between zones are closed. `owner[z]` is the obstacle
    index of zone z, or FENCE, or BRIDGE."""

    def __init__(self, obstacles, margin_m: float, gap_m: float = 0.0, circle_sides: int = CIRCLE_SIDES,
                 inclusion=(), fence_margin_m: float = 2.0, unbridged_from: int | None = None):
        self.obstacles = list(obstacles)
        self.inclusion = list(inclusion)
        self.margin = margin_m
        self.zones, self.owner = [], []
        for k, o in enumerate(self.obstacles):
            for z in inflate_parts(o, margin_m, circle_sides):
                self.zones.append(z)
                self.owner.append(k)
        for shape in self.inclusion:
            for z in fence_outside(shape, fence_margin_m, circle_sides):
                self.zones.append(z)
                self.owner.append(FENCE)
        # bridges across corridors narrower than gap_m; none beside the obstacles from
        # index unbridged_from on (sensed shapes: outlines guessed larger than the
        # obstacle, by up to a beam's width and the depth assumed behind it, so the
        # corridor beside them is wider than it measures)
        open_ = None if unbridged_from is None else [k >= unbridged_from for k in self.owner]
        for z in gap_bridges(self.zones, gap_m, self.owner, open_):
            self.zones.append(z)
            self.owner.append(BRIDGE)
        self.cs = ConvexSet(self.zones)
        self._graph = None

    def obstacle_of(self, z):
        """The obstacle index of zone z, or None (a fence, a bridge)."""
        if z is None:
            return None
        k = self.owner[z]
        return k if k >= 0 else None

    @property
    def graph(self) -> VisibilityGraph:
        if self._graph is None:
            self._graph = VisibilityGraph(self.zones)
        return self._graph

    def __len__(self):
        return len(self.zones)

    # -- checks --------------------------------------------------------------
    def inside(self, p, tol=TOL) -> list[int]:
        if not self.zones:
            return []
        return np.nonzero(self.cs.inside([p], tol)[0])[0].tolist()

    def segments_blocked(self, A, B, clearance: float = 0.0, ignore_at=None) -> bool:
        """Any of the segments A[k]-B[k] comes within `clearance` of the inside of a
        zone. ignore_at: the segments' common start point; a zone it has drifted into
        only blocks segments that go deeper into it (the vehicle may leave a zone)."""
        if not self.zones or len(A) == 0:
            return False
        ignore = None
        if ignore_at is not None:
            inz = self.inside(ignore_at)
            if inz:
                D = np.asarray(B, dtype=float) - np.asarray(ignore_at, dtype=float)
                if not self.cs.leaving(ignore_at, D, inz).all():
                    return True
                ignore = np.zeros((len(A), len(self.zones)), dtype=bool)
                ignore[:, inz] = True
        return bool(self.cs.segments_blocked(A, B, tol=-clearance, ignore=ignore).any())

    def blocked_intervals(self, leg, s0: float, length: float, clearance=0.0):
        """Stretches of a leg inside zones (grown by `clearance`), from along s0 for
        `length` m. Returns sorted, merged [(S_in, S_out, [zones])] in metres from s0."""
        out = []
        s_start = max(0.0, min(s0, leg.length))
        ax, ay = leg.point_at(s_start)
        bx, by = leg.x1, leg.y1
        seg_len = leg.length - s_start
        if seg_len > 1e-9:
            for z in range(len(self.zones)):
                iv = clip_segment(ax, ay, bx, by, self.cs.N[z], self.cs.d[z],
                                  self.cs.valid[z], tol=-clearance)
                if iv is not None:
                    out.append((iv[0] * seg_len, iv[1] * seg_len, z))
        out.sort()
        merged = []
        for a, b, z in out:
            if merged and a <= merged[-1][1] + 1e-9:
                merged[-1][1] = max(merged[-1][1], b)
                merged[-1][2].append(z)
            else:
                merged.append([a, b, [z]])
        return [(a, b, zs) for a, b, zs in merged if a < length]

    def nearest_safe(self, x: float, y: float, offset_m: float = 0.2, reach_m: float = 200.0,
                     reach_from=None):
        """The point nearest (x, y) that is offset_m outside every zone (on the boundary
        of the union of the zones grown by offset_m), or None when there is none within
        reach_m. Each grown zone's edges are clipped against the other grown zones: what
        is left is the union's boundary, so a point deep in two overlapping zones gets
        its true nearest exit (also in a notch between them), not the nearest edge of
        one zone that lies inside the other.

        reach_from: a point outside the zones the vehicle comes from. An exit into a
        pocket enclosed by zones cannot be flown to from there: the nearest exit with a
        route from reach_from is taken (docs/paper.md, "Nearest safe point")."""
        if len(self.cs) == 0:
            return (x, y)
        exits = self._exits(x, y, offset_m, reach_m)
        # stable: among equally near exits the first found, as a strict minimum would
        exits.sort(key=lambda e: e[0])
        if not exits:
            return None
        if reach_from is not None and len(exits) > 1:
            # from inside a zone (a previous waypoint in one), from where it is left
            ref = self.nearest_safe(*reach_from, offset_m, reach_m) if self.inside(reach_from) \
                else tuple(reach_from)
            if ref is not None:
                for _, ex, ey in exits[:MAX_EXITS_TRIED]:
                    if self.graph.shortest_path(ref, (ex, ey)) is not None:
                        return (ex, ey)
        return (exits[0][1], exits[0][2])

    def _exits(self, x: float, y: float, g: float, reach_m: float) -> list:
        """The points of the union's boundary (the zones grown by g) nearest (x, y), one
        per free part of each grown edge, within reach_m: [(distance, x, y), ...]."""
        cs = self.cs
        bb = cs.bbox
        near = np.nonzero((bb[:, 0] - reach_m - g <= x) & (x <= bb[:, 2] + reach_m + g) &
                          (bb[:, 1] - reach_m - g <= y) & (y <= bb[:, 3] + reach_m + g))[0].tolist()
        grown = {z: _grown_vertices(cs, z, g) for z in near}
        exits = []
        for z in near:
            poly = grown[z]
            n = len(poly)
            others = [o for o in near if o != z and
                      not (bb[o, 0] - g > bb[z, 2] + g or bb[z, 0] - g > bb[o, 2] + g or
                           bb[o, 1] - g > bb[z, 3] + g or bb[z, 1] - g > bb[o, 3] + g)]
            for i in range(n):
                ax, ay = poly[i]
                bx, by = poly[(i + 1) % n]
                dx, dy = bx - ax, by - ay
                L2 = dx * dx + dy * dy
                if L2 < 1e-18:
                    continue
                tp = ((x - ax) * dx + (y - ay) * dy) / L2
                free = [(0.0, 1.0)]
                for o in others:
                    m = cs.valid[o]
                    # (an edge on the other's boundary, shared by parts, is not inside it)
                    iv = clip_segment(ax, ay, bx, by, cs.N[o][m], cs.d[o][m] + g, [True] * int(m.sum()), tol=1e-6)
                    if iv is None:
                        continue
                    free = _cut(free, iv[0], iv[1])
                    if not free:
                        break
                for a, b in free:
                    t = min(max(tp, a), b)
                    ex, ey = ax + t * dx, ay + t * dy
                    d = math.hypot(ex - x, ey - y)
                    if d <= reach_m:
                        exits.append((d, float(ex), float(ey)))
        return exits

    def path_clear(self, pts, cut_m: float = 0.0, ignore=()) -> bool:
        """The polyline pts intrudes at most cut_m into any zone (zones in `ignore`
        are not tested)."""
        if not self.zones or len(pts) < 2:
            return True
        A = np.asarray(pts[:-1], dtype=float)
        B = np.asarray(pts[1:], dtype=float)
        mask = None
        if ignore:
            mask = np.zeros((len(A), len(self.zones)), dtype=bool)
            mask[:, list(ignore)] = True
        return not bool(self.cs.segments_blocked(A, B, tol=cut_m, ignore=mask).any())

    # -- planning ------------------------------------------------------------
    def eq13_side(self, z: int, x: float, y: float, psi: float) -> int:
        """Eq. 13: +1 (leftmost vertex) if delta_l <= delta_r, else -1 (rightmost).
        Leftmost/rightmost are the zone's extreme bearings seen from the vehicle."""
        poly = self.cs.polygons[z]
        ref = math.atan2(poly[:, 1].mean() - y, poly[:, 0].mean() - x)
        rel = [wrap_pi(math.atan2(py - y, px - x) - ref) for px, py in poly]
        psi_l = ref + max(rel)
        psi_r = ref + min(rel)
        d_l = abs(wrap_pi(psi_l - psi))
        d_r = abs(wrap_pi(psi_r - psi))
        return 1 if d_l <= d_r else -1

    def route(self, start, goal, first_zone=None, side=0):
        """Shortest route start -> goal; with side != 0, passing first_zone on that
        side (+1 left, -1 right of the line start -> goal)."""
        if first_zone is None or side == 0:
            return self.graph.shortest_path(start, goal)
        poly = self.cs.polygons[first_zone]
        cx, cy = poly[:, 0].mean(), poly[:, 1].mean()
        dx, dy = goal[0] - start[0], goal[1] - start[1]
        L = math.hypot(dx, dy) or 1.0
        # a ray from the zone to the side *not* taken; routes must not cross it
        rx, ry = (dy / L, -dx / L) if side > 0 else (-dy / L, dx / L)
        far = 1e5
        ray = ((cx, cy), (cx + far * rx, cy + far * ry))
        return self.graph.shortest_path(start, goal, forbid=ray)

    def side_of(self, route, z: int) -> int:
        """Which side of zone z a route passes: +1 left, -1 right of start->goal."""
        (sx, sy), (gx, gy) = route[0], route[-1]
        poly = self.cs.polygons[z]
        cx, cy = poly[:, 0].mean(), poly[:, 1].mean()
        # the side of the zone centre relative to the route: right of the route = route passes left
        for i in range(len(route) - 1):
            (ax, ay), (bx, by) = route[i], route[i + 1]
            dx, dy = gx - sx, gy - sy
            L = math.hypot(dx, dy) or 1.0
            nx, ny = -dy / L, dx / L  # left normal of start->goal
            far = 1e5
            if segments_cross((ax, ay), (bx, by), (cx, cy), (cx + far * nx, cy + far * ny)):
                return 1
            if segments_cross((ax, ay), (bx, by), (cx, cy), (cx - far * nx, cy - far * ny)):
                return -1
        return 0
