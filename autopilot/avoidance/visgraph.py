"""Visibility graph over inflated convex obstacles (Lozano-Perez & Wesley 1979).

Nodes are the inflated vertices that are not inside another inflated obstacle (so
obstacles that touch or overlap are flown around as one). Only *bitangent* edges are
kept: a shortest path bends only at vertices where its line is tangent to that
vertex's polygon, which prunes most pairs before the separating-axis test. The build
is vectorised with numpy; queries are A* with the Euclidean heuristic.
"""
from __future__ import annotations

import heapq
import math

import numpy as np

from ..common.geometry import TOL, ConvexSet, segments_cross


class VisibilityGraph:
    def __init__(self, polygons):
        self.cs = ConvexSet(polygons)
        verts, owner, prev_i, next_i = [], [], [], []
        for k, poly in enumerate(self.cs.polygons):
            base = len(verts)
            m = len(poly)
            for i in range(m):
                verts.append(poly[i])
                owner.append(k)
                prev_i.append(base + (i - 1) % m)
                next_i.append(base + (i + 1) % m)
        self.all_xy = np.asarray(verts, dtype=float).reshape(-1, 2)
        self.all_owner = np.asarray(owner, dtype=int)
        self._prev = np.asarray(prev_i, dtype=int)
        self._next = np.asarray(next_i, dtype=int)
        # vertices inside another obstacle are not nodes
        if len(self.all_xy):
            ins = self.cs.inside(self.all_xy)
            ins[np.arange(len(self.all_xy)), self.all_owner] = False
            self.free = ~ins.any(axis=1)
        else:
            self.free = np.zeros(0, dtype=bool)
        self.adj: list[list[tuple[int, float]]] = [[] for _ in range(len(self.all_xy))]
        self._build()

    # -- build ---------------------------------------------------------------
    def _tangent_at(self, u: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Line through vertex u with direction d keeps u's polygon on one side
        (and so does not enter it at u)."""
        p = self.all_xy[u]
        a = self.all_xy[self._prev[u]] - p
        b = self.all_xy[self._next[u]] - p
        ca = d[:, 0] * a[:, 1] - d[:, 1] * a[:, 0]
        cb = d[:, 0] * b[:, 1] - d[:, 1] * b[:, 0]
        return ca * cb >= -TOL

    def _build(self) -> None:
        idx = np.nonzero(self.free)[0]
        n = len(idx)
        if n < 2:
            return
        iu, iv = np.triu_indices(n, k=1)
        u, v = idx[iu], idx[iv]
        same = self.all_owner[u] == self.all_owner[v]
        # within one convex polygon only its sides are free of its interior
        side = same & ((self._next[u] == v) | (self._prev[u] == v))
        keep = side | ~same
        u, v, side = u[keep], v[keep], side[keep]
        d = self.all_xy[v] - self.all_xy[u]
        tang = side | (self._tangent_at(u, d) & self._tangent_at(v, d))
        u, v = u[tang], v[tang]
        blocked = self.cs.segments_blocked(self.all_xy[u], self.all_xy[v])
        u, v = u[~blocked], v[~blocked]
        w = np.hypot(*(self.all_xy[v] - self.all_xy[u]).T)
        for a, b, c in zip(u.tolist(), v.tolist(), w.tolist()):
            self.adj[a].append((b, c))
            self.adj[b].append((a, c))

    # -- queries -------------------------------------------------------------
    def visible_from(self, p, ignore_polys=()) -> tuple[np.ndarray, np.ndarray]:
        """Free nodes visible from point p whose line from p is tangent at the node."""
        idx = np.nonzero(self.free)[0]
        if len(idx) == 0:
            return idx, np.zeros(0)
        P = np.broadcast_to(np.asarray(p, dtype=float), (len(idx), 2))
        d = self.all_xy[idx] - P
        ok = self._tangent_at(idx, d)
        idx, P = idx[ok], P[ok]
        ignore = None
        if ignore_polys:
            out = self.cs.leaving(p, self.all_xy[idx] - P, ignore_polys)
            idx, P = idx[out], P[out]
            ignore = np.zeros((len(idx), len(self.cs)), dtype=bool)
            ignore[:, list(ignore_polys)] = True
        blocked = self.cs.segments_blocked(P, self.all_xy[idx], ignore=ignore)
        idx = idx[~blocked]
        return idx, np.hypot(*(self.all_xy[idx] - np.asarray(p, dtype=float)).T)

    def containing(self, p) -> list[int]:
        """Inflated polygons that strictly contain point p."""
        if len(self.cs) == 0:
            return []
        return np.nonzero(self.cs.inside([p])[0])[0].tolist()

    def shortest_path(self, start, goal, forbid=None):
        """Shortest collision-free polyline start -> goal as a list of (x, y), or None.

        A start inside an inflated zone may leave it (edges from the start may cross the
        zones containing it only outwards); the goal must be outside every zone. forbid: a segment
        ((x, y), (x, y)) the route must not cross (used to choose a side)."""
        start = (float(start[0]), float(start[1]))
        goal = (float(goal[0]), float(goal[1]))
        if self.containing(goal):
            return None
        xy = self.all_xy
        if forbid is None:
            def crosses(a, b):
                return False
        else:
            fa, fb = forbid

            def crosses(a, b):
                return segments_cross(a, b, fa, fb)
        s_in = self.containing(start)
        direct = self.cs.segments_blocked([start], [goal], ignore=self._mask(s_in, 1))[0] or \
            (s_in and not self.cs.leaving(start, [(goal[0] - start[0], goal[1] - start[1])], s_in)[0])
        if not direct and not crosses(start, goal):
            return [start, goal]
        s_nodes, s_w = self.visible_from(start, s_in)
        g_nodes, g_w = self.visible_from(goal)
        if len(s_nodes) == 0 or len(g_nodes) == 0:
            return None
        goal_w = {n: w for n, w in zip(g_nodes.tolist(), g_w.tolist())
                  if not crosses(goal, (xy[n, 0], xy[n, 1]))}
        goal_parent, came = self._astar(start, goal, s_nodes, s_w, goal_w, crosses, forbid is not None)
        if goal_parent is None:
            return None
        route = [goal]
        nd = goal_parent
        while nd is not None:
            route.append((float(xy[nd, 0]), float(xy[nd, 1])))
            nd = came[nd]
        route.append(start)
        route.reverse()
        return route

    def _astar(self, start, goal, s_nodes, s_w, goal_w, crosses, forbidding: bool):
        """A* over the visibility graph from the nodes the start sees (s_nodes, at s_w)
        to the goal (seen from the nodes in goal_w, at their weights), no edge crossing
        the forbidden segment -> (the goal's parent node or None, each node's parent)."""
        xy = self.all_xy
        gx, gy = goal
        # A*: node -1 is the goal
        dist = {}
        came = {}
        heap = []
        for nd, w in zip(s_nodes.tolist(), s_w.tolist()):
            if crosses(start, (xy[nd, 0], xy[nd, 1])):
                continue
            if w < dist.get(nd, math.inf):
                dist[nd] = w
                came[nd] = None
                heapq.heappush(heap, (w + math.hypot(xy[nd, 0] - gx, xy[nd, 1] - gy), w, nd))
        best_goal = math.inf
        goal_parent = None
        done = set()
        while heap:
            f, g, nd = heapq.heappop(heap)
            if f >= best_goal:
                break
            if nd in done:
                continue
            done.add(nd)
            gw = goal_w.get(nd)
            if gw is not None and g + gw < best_goal:
                best_goal = g + gw
                goal_parent = nd
            for nb, w in self.adj[nd]:
                ng = g + w
                if ng < dist.get(nb, math.inf):
                    if forbidding and crosses((xy[nd, 0], xy[nd, 1]), (xy[nb, 0], xy[nb, 1])):
                        continue
                    dist[nb] = ng
                    came[nb] = nd
                    heapq.heappush(heap, (ng + math.hypot(xy[nb, 0] - gx, xy[nb, 1] - gy), ng, nb))
        return goal_parent, came

    def _mask(self, polys, k):
        if not polys:
            return None
        m = np.zeros((k, len(self.cs)), dtype=bool)
        m[:, polys] = True
        return m


def path_length(route) -> float:
    return sum(math.dist(route[i], route[i + 1]) for i in range(len(route) - 1))
