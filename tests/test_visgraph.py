"""Visibility graph: shortest paths equal a brute-force answer and never enter a zone."""
import heapq
import math
import random

import pytest

from autopilot.avoidance.zones import BRIDGE, SafetyZones, clip_segment
from autopilot.common.geometry import (Circle, ConvexSet, Polygon, convex_hull, convex_parts, inflate_obstacle,
                                       inflate_parts, is_simple_polygon, point_in_polygon,
                                       polygon_boundary_distance)
from autopilot.avoidance.visgraph import VisibilityGraph, path_length
from tools.examples import n_examples


def random_field(rng, n, size=100.0):
    obs = []
    for _ in range(n):
        cx, cy = rng.uniform(10, size - 10), rng.uniform(10, size - 10)
        if rng.random() < 0.3:
            obs.append(Circle((cx, cy), rng.uniform(2, 8)))
        else:
            w, h, a = rng.uniform(3, 20), rng.uniform(3, 20), rng.uniform(0, math.pi)
            c, s = math.cos(a), math.sin(a)
            pts = [(cx + c * x - s * y, cy + s * x + c * y)
                   for x, y in ((-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2))]
            obs.append(Polygon(tuple(pts)))
    return obs


def brute_force(zones, start, goal):
    """All-pairs visibility with Cyrus-Beck clipping, then Dijkstra."""
    cs = ConvexSet(zones)
    nodes = [start, goal]
    for k, z in enumerate(zones):
        for v in z:
            if not any(inside_zone(v, zz) for j, zz in enumerate(zones) if j != k):
                nodes.append(tuple(v))

    def free(a, b):
        for z in range(len(zones)):
            iv = clip_segment(a[0], a[1], b[0], b[1], cs.N[z], cs.d[z], cs.valid[z], tol=1e-6)
            if iv is not None and (iv[1] - iv[0]) * math.dist(a, b) > 1e-6:
                return False
        return True

    n = len(nodes)
    dist = [math.inf] * n
    dist[0] = 0.0
    heap = [(0.0, 0)]
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u]:
            continue
        if u == 1:
            return d
        for v in range(n):
            if v != u and free(nodes[u], nodes[v]):
                nd = d + math.dist(nodes[u], nodes[v])
                if nd < dist[v] - 1e-12:
                    dist[v] = nd
                    heapq.heappush(heap, (nd, v))
    return None


def inside_zone(p, zone, tol=1e-6):
    return point_in_polygon(p[0], p[1], zone) and polygon_boundary_distance(p[0], p[1], zone) > tol


# the brute-force reference is cubic in the zones' vertices (rounded corners: 5 per
# corner): ten seeds in the fast tier, the other twenty with the whole flights
@pytest.mark.parametrize("seed", [s if s < n_examples(10, fast=3) else pytest.param(s, marks=pytest.mark.slow) for s in range(30)])
def test_shortest_path_equals_brute_force(seed):
    rng = random.Random(seed)
    zones = [inflate_obstacle(o, rng.choice([0.0, 2.0, 5.0])) for o in random_field(rng, rng.randint(3, 10))]
    start = (rng.uniform(-5, 0), rng.uniform(0, 100))     # across the field, so routes bend
    goal = (rng.uniform(100, 105), rng.uniform(0, 100))
    g = VisibilityGraph(zones)
    route = g.shortest_path(start, goal)
    ref = brute_force(zones, start, goal)
    if ref is None:
        assert route is None
        return
    assert route is not None
    assert route[0] == pytest.approx(start) and route[-1] == pytest.approx(goal)
    assert path_length(route) == pytest.approx(ref, rel=1e-9, abs=1e-6)
    for a, b in zip(route[:-1], route[1:]):
        for i in range(1, 200):
            t = i / 200
            p = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
            assert not any(inside_zone(p, z) for z in zones)


def test_walled_in_goal_has_no_path():
    ring = []
    for k in range(12):   # a ring of overlapping squares around (50, 50)
        a = 2 * math.pi * k / 12
        cx, cy = 50 + 20 * math.cos(a), 50 + 20 * math.sin(a)
        ring.append(Polygon(((cx - 6, cy - 6), (cx + 6, cy - 6), (cx + 6, cy + 6), (cx - 6, cy + 6))))
    g = VisibilityGraph([inflate_obstacle(o, 2.0) for o in ring])
    assert g.shortest_path((0, 0), (50, 50)) is None
    assert g.shortest_path((0, 0), (100, 100)) is not None


def test_touching_obstacles_are_flown_around_as_one():
    wall = [Polygon(((40, y), (50, y), (50, y + 10), (40, y + 10))) for y in range(0, 100, 10)]
    g = VisibilityGraph([inflate_obstacle(o, 5.0) for o in wall])
    route = g.shortest_path((0, 50), (100, 50))
    assert route is not None
    # around an end of the wall, outside its inflated outline
    assert any(p[1] >= 105 - 1e-6 or p[1] <= -5 + 1e-6 for p in route[1:-1])


L_SHAPE = Polygon(((0, 0), (20, 0), (20, 5), (5, 5), (5, 20), (0, 20)))
U_SHAPE = Polygon(((0, 0), (30, 0), (30, 20), (25, 20), (25, 5), (5, 5), (5, 20), (0, 20)))


def _dist(o, x, y):
    if isinstance(o, Circle):
        return o.distance(x, y)
    return 0.0 if point_in_polygon(x, y, o.vertices) else polygon_boundary_distance(x, y, o.vertices)


@pytest.mark.parametrize("obs", [Polygon(((0, 0), (10, 0), (10, 10), (0, 10))), Polygon(((0, 0), (10, 0), (0, 1))),
                                 Circle((0, 0), 3.0), L_SHAPE, U_SHAPE], ids=["square", "sliver", "circle", "L", "U"])
def test_zones_contain_and_hug_the_minkowski_buffer(obs):
    r = 5.0
    parts = inflate_parts(obs, r)
    # every zone vertex is within 2 % of r beyond the true buffer (corners in 22.5 deg
    # steps: r / cos(11.25 deg); circles as 32-gons: (R + r) / cos(pi / 32))
    R_out = (obs.radius + r) / math.cos(math.pi / 32) - obs.radius if isinstance(obs, Circle) \
        else r / math.cos(math.pi / 16)
    for z in parts:
        for x, y in z:
            assert _dist(obs, x, y) <= R_out + 1e-6
            if not any(point_in_polygon(x, y, o) and polygon_boundary_distance(x, y, o) > 1e-6
                       for o in parts if o is not z):
                assert _dist(obs, x, y) >= r - 1e-6     # on the union's boundary: r out at least
    rng = random.Random(5)
    xs = [v[0] for z in parts for v in z]
    ys = [v[1] for z in parts for v in z]
    for _ in range(3000):    # every point within r of the shape is in a zone, none far from it is
        x, y = rng.uniform(min(xs) - 1, max(xs) + 1), rng.uniform(min(ys) - 1, max(ys) + 1)
        d = _dist(obs, x, y)
        inside = any(point_in_polygon(x, y, z) for z in parts)
        if d < r - 1e-9:
            assert inside
        elif d > R_out + 1e-9:
            assert not inside


def _area(p):
    return 0.5 * sum(p[i][0] * p[(i + 1) % len(p)][1] - p[(i + 1) % len(p)][0] * p[i][1] for i in range(len(p)))


@pytest.mark.parametrize("seed", range(25))
def test_convex_parts_cover_a_simple_polygon_exactly(seed):
    rng = random.Random(seed)
    n = rng.randint(4, 12)
    angles = sorted(rng.uniform(0, 2 * math.pi) for _ in range(n))
    poly = [(rng.uniform(3, 20) * math.cos(a), rng.uniform(3, 20) * math.sin(a)) for a in angles]   # star-shaped
    if not is_simple_polygon(poly):
        pytest.skip("not simple")
    parts = convex_parts(poly)
    for part in parts:
        assert len(part) >= 3 and _area(part) > 0
        for i in range(len(part)):      # convex, counter-clockwise
            (ax, ay), (bx, by), (cx, cy) = part[i - 1], part[i], part[(i + 1) % len(part)]
            assert (bx - ax) * (cy - by) - (by - ay) * (cx - bx) >= -1e-9
    assert sum(_area(p) for p in parts) == pytest.approx(abs(_area(poly)), rel=1e-9)
    for _ in range(400):
        x, y = rng.uniform(-20, 20), rng.uniform(-20, 20)
        assert point_in_polygon(x, y, poly) == any(point_in_polygon(x, y, p) for p in parts) or \
            polygon_boundary_distance(x, y, poly) < 1e-6


def test_concave_shapes_split_into_few_parts_and_keep_their_pocket():
    assert len(convex_parts(L_SHAPE.vertices)) == 2 and len(convex_parts(U_SHAPE.vertices)) == 3
    zs = SafetyZones([U_SHAPE], 5.0, 4.0)
    pocket = (15.0, 15.0)        # 10 m from both prongs and from the bottom: outside the 5 m zones
    assert zs.inside(pocket) == []
    route = zs.graph.shortest_path((15.0, 40.0), pocket)
    assert route == [(15.0, 40.0), pocket]      # straight in, between the prongs
    # the hull would have closed it
    assert point_in_polygon(*pocket, inflate_obstacle(U_SHAPE, 5.0))


def test_nearest_safe_point_is_the_nearest_exit_of_the_union():
    """Against shapely's exact buffers (an independent reference): for points deep in
    two overlapping zones, in a notch between two zones, in a pocket."""
    shapely = pytest.importorskip("shapely")
    from shapely.geometry import Point
    from shapely.geometry import Polygon as ShPolygon
    from shapely.ops import nearest_points, unary_union
    obstacles = [Polygon(((0, 0), (10, 0), (10, 10), (0, 10))), Circle((17, 5), 3.0),
                 Polygon(((0, 20), (12, 28), (0, 30))), U_SHAPE.__class__(tuple((x + 40, y) for x, y in U_SHAPE.vertices))]
    zs = SafetyZones(obstacles, 5.0, 4.0)
    geo = [Point(o.center).buffer(o.radius + 5, quad_segs=64) if isinstance(o, Circle) else
           ShPolygon(o.vertices).buffer(5.0, quad_segs=64) for o in obstacles]
    union = unary_union(geo)
    rng = random.Random(3)
    n = 0
    while n < 200:
        x, y = rng.uniform(-6, 76), rng.uniform(-6, 36)
        if not zs.inside((x, y)):
            continue
        n += 1
        sx, sy = zs.nearest_safe(x, y)
        assert zs.inside((sx, sy)) == []
        poly = next(g for g in getattr(union, "geoms", [union]) if g.contains(Point(x, y)) or
                    g.exterior.distance(Point(x, y)) < 1e-9) if union.contains(Point(x, y)) else None
        if poly is None:            # inside a zone polygon, within its 2 % outside the true buffer
            assert math.hypot(sx - x, sy - y) < 0.5
            continue
        q = nearest_points(poly.boundary, Point(x, y))[0]
        d_true = q.distance(Point(x, y))
        d = math.hypot(sx - x, sy - y)
        assert d_true - 1e-6 <= d <= d_true + 0.2 + 0.15     # offset 0.2 m, zones up to 0.1 m out
        assert math.hypot(sx - q.x, sy - q.y) < 0.5 or abs(d - d_true) < 0.35


def test_gaps_between_groups_are_bridged_notches_within_a_group_are_not():
    # two squares 3 m apart: their 5 m zones overlap, one group; a third square 13 m off
    # the first leaves a 3 m corridor between the groups, which is closed
    A = Polygon(((0, 0), (10, 0), (10, 10), (0, 10)))
    B = Polygon(((13, 0), (23, 0), (23, 10), (13, 10)))
    C = Polygon(((0, 23), (23, 23), (23, 33), (0, 33)))
    zs = SafetyZones([A, B, C], 5.0, 4.0)
    assert BRIDGE in zs.owner
    assert zs.graph.shortest_path((11.5, -20), (11.5, 16.5)) is None or \
        zs.inside((11.5, 16.5)) != []          # the corridor y = 15..18 is closed
    zs2 = SafetyZones([A, B], 5.0, 4.0)
    assert BRIDGE not in zs2.owner             # A and B are one group: no bridge between them


def test_inclusion_fence_keeps_routes_inside_by_the_margin():
    fence = Polygon(((0, 0), (100, 0), (100, 60), (60, 60), (60, 100), (0, 100)))    # an L
    wall = Polygon(((30, 20), (34, 20), (34, 80), (30, 80)))
    zs = SafetyZones([wall], 5.0, 4.0, inclusion=[fence], fence_margin_m=2.0)
    assert zs.inside((50, 50)) == [] and zs.inside((1, 50)) != [] and zs.inside((80, 80)) != []
    route = zs.graph.shortest_path((10, 50), (90, 30))
    assert route is not None
    for (ax, ay), (bx, by) in zip(route[:-1], route[1:]):
        for k in range(51):
            x, y = ax + (bx - ax) * k / 50, ay + (by - ay) * k / 50
            assert point_in_polygon(x, y, fence.vertices)
            assert polygon_boundary_distance(x, y, fence.vertices) >= 2.0 - 1e-6
    # a point outside the fence has its safe point inside, by the margin
    sx, sy = zs.nearest_safe(110, 30)
    assert sx == pytest.approx(98.0 - 0.2, abs=0.15) and sy == pytest.approx(30, abs=0.2)
    circ = SafetyZones([], 5.0, 0.0, inclusion=[Circle((0, 0), 50.0)], fence_margin_m=3.0)
    sx, sy = circ.nearest_safe(60, 0)
    assert 46.5 <= math.hypot(sx, sy) <= 47.0


def test_polygon_helpers():
    assert convex_hull([(0, 0), (1, 0), (1, 1), (0, 1), (0.5, 0.5)]) == [(0, 0), (1, 0), (1, 1), (0, 1)]
    assert is_simple_polygon([(0, 0), (1, 0), (1, 1), (0, 1)])
    assert not is_simple_polygon([(0, 0), (1, 1), (1, 0), (0, 1)])   # a bow tie


def test_eq13_side_choice():
    av = SafetyZones([Polygon(((40, -10), (60, -10), (60, 30), (40, 30)))], 0.0)
    # the zone spans bearings -14..37 deg from the origin: heading 0 is closer to the right edge
    assert av.eq13_side(0, 0, 0, 0.0) == -1
    assert av.eq13_side(0, 0, 0, math.radians(30)) == 1
    left = av.route((0, 0), (100, 0), 0, +1)
    right = av.route((0, 0), (100, 0), 0, -1)
    assert max(p[1] for p in left) == pytest.approx(30) and min(p[1] for p in right) == pytest.approx(-10)
    assert av.side_of(left, 0) == 1 and av.side_of(right, 0) == -1


# a frame of four overlapping bars (one group): its zones enclose a 22 m square pocket
FRAME = [Polygon(((0, 0), (40, 0), (40, 4), (0, 4))), Polygon(((0, 36), (40, 36), (40, 40), (0, 40))),
         Polygon(((0, 0), (4, 0), (4, 40), (0, 40))), Polygon(((36, 0), (40, 0), (40, 40), (36, 40)))]


def test_nearest_safe_point_reached_from_outside_is_never_in_an_enclosed_pocket():
    """(20, 7) is in the bottom bar's zone, 2.2 m from the pocket the frame encloses and
    12.2 m from the outside. Without a point to come from, the nearest exit is the
    pocket's; from outside (or from a waypoint inside a zone, left to the outside) it is
    the outside's, and from inside the pocket the pocket's."""
    zs = SafetyZones(FRAME, 5.0, 4.0)
    assert zs.graph.shortest_path((20.0, -20.0), (20.0, 20.0)) is None      # enclosed
    sx, sy = zs.nearest_safe(20.0, 7.0)
    assert abs(sx - 20.0) < 1e-6 and 9.2 - 1e-6 <= sy < 9.4
    sx, sy = zs.nearest_safe(20.0, 7.0, reach_from=(20.0, -20.0))
    assert abs(sx - 20.0) < 1e-6 and -5.4 < sy <= -5.2 + 1e-6
    assert zs.graph.shortest_path((20.0, -20.0), (sx, sy)) is not None
    sx, sy = zs.nearest_safe(20.0, 7.0, reach_from=(20.0, -3.0))        # itself in the zone
    assert -5.4 < sy <= -5.2 + 1e-6
    sx, sy = zs.nearest_safe(20.0, 7.0, reach_from=(20.0, 20.0))        # inside the pocket
    assert 9.2 - 1e-6 <= sy < 9.4


def test_nearest_safe_point_in_a_narrow_notch_agrees_with_the_judges():
    """Two zones crossing at a shallow angle leave a notch whose tip is on both zones'
    boundaries: the point 0.2 m outside both lies 0.2 / sin(a / 2) deeper in the notch
    (docs/paper.md). The judge's independent construction (shapely, exact buffers)
    finds the same point, within the autopilot's zone approximation."""
    from uqh_sitl.evaluation.judge import Zones
    a = math.radians(12.0)
    bar1 = Polygon(((0, -1), (120, -1), (120, 1), (0, 1)))
    c, s = math.cos(a), math.sin(a)
    bar2 = Polygon(tuple((c * x - s * y, s * x + c * y) for x, y in ((0, -1), (120, -1), (120, 1), (0, 1))))
    zs = SafetyZones([bar1, bar2], 5.0, 4.0)
    jz = Zones([bar1, bar2], 5.0, 4.0)
    # a point inside both zones, just below the notch's tip
    tip_x = 6.0 * (1.0 + c) / s     # bar1's zone edge y = 6 meets bar2's lower one here
    p = (tip_x - 3.0, 5.5)
    assert zs.inside(p) and jz.inside(*p)
    ap = zs.nearest_safe(*p, reach_from=(100.0, 12.0))
    jd = jz.safe_point(*p, reach_from=(100.0, 12.0))
    assert math.dist(ap, jd) < 0.6
    # in the notch, deeper than its tip: 0.2 / sin(6 deg) = 1.9 m along the bisector
    assert jd[0] > tip_x + 1.5 and zs.inside(jd) == []


def test_a_pocket_open_through_a_slit_is_reachable_for_the_autopilot_and_the_judge_alike():
    """The frame again, its right bar moved out so that a 0.3 m slit (narrower than the
    0.4 m the zones grown by 0.2 m leave) opens the pocket at its top right. A route may
    touch the zones, so the pocket is reachable: the pocket's exit is the safe point of
    (20, 7) from outside, for the autopilot and for the judge (multi seed 152 had a
    pocket like it, which the judge first took for enclosed)."""
    from uqh_sitl.evaluation.judge import Zones
    obs = [Polygon(((0, 0), (54.3, 0), (54.3, 4), (0, 4))), Polygon(((0, 36), (40, 36), (40, 40), (0, 40))),
           Polygon(((0, 0), (4, 0), (4, 40), (0, 40))), Polygon(((50.3, 0), (54.3, 0), (54.3, 44), (50.3, 44)))]
    zs = SafetyZones(obs, 5.0, 4.0)
    assert BRIDGE not in zs.owner                            # one group: no bridge closes the slit
    ap = zs.nearest_safe(20.0, 7.0, reach_from=(20.0, -20.0))
    jd = Zones(obs, 5.0, 4.0).safe_point(20.0, 7.0, reach_from=(20.0, -20.0))
    assert abs(ap[1] - 9.2) < 0.2 and abs(jd[1] - 9.2) < 0.2 and math.dist(ap, jd) < 0.3
