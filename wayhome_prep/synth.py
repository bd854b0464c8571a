"""Deterministic synthetic WOMD scenarios, for ``make demo``, tests and benchmarks.

A scenario is laid out in a *local frame* (metres; the junction at the origin, the main road
along x), then optionally bent (curvature up to 1/300 m), rotated and translated to WOMD-like
world coordinates (x, y ~ U(-8000, 8000) m, z ~ U(-200, 200) m). Layouts: a 4-way
intersection of two multi-lane roads, a T-junction, an arterial with a mid-block crossing, a
freeway. Calibrated on the two real records in ``shared/data/womd``: lanes are 5-40 m pieces
sampled every 0.5 m, about 60 % of the states are valid, sizes are constant per track, and
velocities are backward differences of the positions (as in WOMD). Each scenario depends
only on ``(seed, index)``.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass

import numpy as np

from .builder import ScenarioBuilder
from .io.encode import encode_example, encode_scenario
from .io.tfrecord import write_records
from .scenario import Scenario
from .womd import (CURRENT_STEP, EXAMPLE_AGENT_SLOTS, NUM_STEPS, LaneType, MapKind, ObjectType,
                   RoadEdgeType, SignalState)

DS = 0.5                                      # map sample spacing (m)
TAU = 2 * np.pi
T_S = (np.arange(NUM_STEPS) - CURRENT_STEP) / 10.0   # time of each step from the current one (s)
BIKE_W = 1.6                                  # bike lane width (m)
LANE_RUN, LINE_RUN, EDGE_RUN = (20, 80), (40, 160), (80, 400)   # points per map feature
GO, CAUTION, STOP = int(SignalState.GO), int(SignalState.CAUTION), int(SignalState.STOP)
VEH, PED, CYC = int(ObjectType.VEHICLE), int(ObjectType.PEDESTRIAN), int(ObjectType.CYCLIST)


# ------------------------------------------------------------------------- geometry

@dataclass(frozen=True)
class _Frame:
    """Local -> world: bend (curvature ``kappa``, 1/m), rotate by ``yaw`` (rad), translate by
    ``origin`` (m); the ground is the plane z = origin_z + local_xy . grade."""

    kappa: float
    yaw: float
    origin: np.ndarray
    grade: np.ndarray

    def xy(self, p: np.ndarray) -> np.ndarray:
        x, y = p[..., 0], p[..., 1]
        if self.kappa:
            th = self.kappa * x
            x, y = np.sin(th) / self.kappa - y * np.sin(th), (1 - np.cos(th)) / self.kappa + y * np.cos(th)
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.stack([c * x - s * y + self.origin[0], s * x + c * y + self.origin[1]], -1)

    def z(self, p: np.ndarray) -> np.ndarray:
        return self.origin[2] + p @ self.grade

    def points(self, p: np.ndarray) -> np.ndarray:
        """[n, 2] local -> [n, 3] world (m)."""
        return np.concatenate([self.xy(p), self.z(p)[:, None]], 1)

    def heading(self, h: np.ndarray, p: np.ndarray) -> np.ndarray:
        return h + self.yaw + self.kappa * p[..., 0]


def _line(a: float, b: float) -> np.ndarray:
    """Arc lengths from a to b (m), every DS metres."""
    return np.linspace(a, b, max(2, int(round(abs(b - a) / DS)) + 1))


def _hermite(p0, d0, p1, d1) -> np.ndarray:
    """Cubic Hermite curve from p0 (unit direction d0) to p1 (d1), resampled every DS m: [n, 2]."""
    turn = abs((np.arctan2(d1[1], d1[0]) - np.arctan2(d0[1], d0[0]) + np.pi) % TAU - np.pi)
    m = np.linalg.norm(p1 - p0) * (1 + 0.17 * turn / (np.pi / 2))  # ~ a circular arc at 90 deg
    t = np.linspace(0, 1, 64)[:, None]
    c = ((2 * t**3 - 3 * t**2 + 1) * p0 + (t**3 - 2 * t**2 + t) * m * d0
         + (3 * t**2 - 2 * t**3) * p1 + (t**3 - t**2) * m * d1)
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(c, axis=0), axis=1))])
    q = np.linspace(0, s[-1], max(2, int(round(s[-1] / DS)) + 1))
    return np.stack([np.interp(q, s, c[:, 0]), np.interp(q, s, c[:, 1])], 1)


@dataclass
class _Road:
    """Cross-section (m): lanes per direction, lane width, median half-width, bike lane,
    parking strip (curb offset beyond the outer lane line), lane type."""

    lanes: int
    width: float
    median: float
    bike: bool
    park: float
    lane_type: int

    def offset(self, j: int) -> float:
        """Lateral offset of lane j's centre from the road centre (j == lanes: bike lane)."""
        if j == self.lanes:
            return self.median + self.lanes * self.width + BIKE_W / 2
        return self.median + (j + 0.5) * self.width

    @property
    def outer(self) -> float:
        return self.median + self.lanes * self.width + BIKE_W * self.bike

    @property
    def edge(self) -> float:
        return self.outer + self.park

    def polylines(self) -> int:
        """Leg-long polylines per side pair (lanes, lines, edges), for the point budget."""
        m = self.median
        return (2 * (self.lanes + self.bike) + 2 * (self.lanes - 1) + 2 * self.bike
                + 2 * (self.park > 1) + (2 if m else 1) + 2 * (m >= 0.8) + 2)


@dataclass
class _Leg:
    """One arm of the junction: direction ``angle`` (rad, pointing away from the centre),
    lanes from ``lo`` (the stop line) to ``hi`` (m from the centre); inbound lanes on the left."""

    angle: float
    road: _Road
    lo: float
    group: int          # signal group: 0 main road, 1 crossing road
    crosswalk: bool
    hi: float = 0.0

    @property
    def u(self) -> np.ndarray:
        return np.array([np.cos(self.angle), np.sin(self.angle)])

    @property
    def n(self) -> np.ndarray:
        return np.array([-np.sin(self.angle), np.cos(self.angle)])

    def at(self, r, lat) -> np.ndarray:
        r, lat = np.broadcast_arrays(np.asarray(r, float), np.asarray(lat, float))
        return r[..., None] * self.u + lat[..., None] * self.n


# --------------------------------------------------------------------------- layout

def _road(rng, kind: str, lanes: int, width: float) -> _Road:
    fwy = kind == "freeway"
    median = rng.uniform(1.5, 4.0) if fwy else (rng.uniform(0.8, 2.5) if rng.random() < 0.3 else 0.0)
    park = 0.3 if fwy or rng.random() < 0.5 else rng.uniform(2.2, 2.6)
    return _Road(int(lanes), width, median, bool(not fwy and rng.random() < 0.25), park,
                 int(LaneType.FREEWAY if fwy else LaneType.SURFACE_STREET))


def _layout(rng) -> tuple[str, list[_Leg]]:
    """The layout kind and its legs (``hi`` still unset)."""
    kind = str(rng.choice(["cross", "tee", "arterial", "freeway"], p=[0.4, 0.25, 0.25, 0.1]))
    w = rng.uniform(3.3, 3.9)
    if kind in ("arterial", "freeway"):
        main = _road(rng, kind, rng.choice([2, 3, 4], p=[0.2, 0.5, 0.3]) + (kind == "freeway"), w)
        lo = rng.uniform(3.0, 4.0) if kind == "arterial" else 1.0
        return kind, [_Leg(0.0, main, lo, 0, kind == "arterial"), _Leg(np.pi, main, lo, 0, False)]
    main = _road(rng, kind, rng.choice([2, 3]), w)
    side = _road(rng, kind, rng.choice([1, 2, 3], p=[0.3, 0.4, 0.3]) if kind == "cross" else rng.choice([1, 2]), w)
    angles = [0.0, np.pi / 2, np.pi, 1.5 * np.pi] if kind == "cross" else [0.0, np.pi, 1.5 * np.pi]
    legs = []
    for a in angles:
        g = int(round(a / (np.pi / 2))) % 2 if kind == "cross" else int(a > 4)
        own, other = (side, main) if g else (main, side)
        legs.append(_Leg(a, own, other.edge + rng.uniform(6.0, 8.0), g, True))
    return kind, legs


def _connectors(legs: list[_Leg]) -> list[tuple]:
    """(leg in, lane in, leg out, lane out, turn, points [n, 2]) of every movement through the
    junction; turn 0 straight, 1 left, 2 right (right-hand traffic)."""
    quad = {int(round(lg.angle / (np.pi / 2))) % 4: i for i, lg in enumerate(legs)}
    out = []
    for k, leg in enumerate(legs):
        rd = leg.road
        for j in range(rd.lanes + rd.bike):
            for turn, dq in ((0, 2), (1, -1), (2, 1)):
                ko = quad.get((int(round(leg.angle / (np.pi / 2))) + dq) % 4)
                if ko is None:
                    continue
                ro = legs[ko].road
                if j == rd.lanes:
                    jo = ro.lanes if turn == 0 and ro.bike else None
                else:
                    jo = {0: min(j, ro.lanes - 1), 1: 0 if j == 0 else None,
                          2: ro.lanes - 1 if j == rd.lanes - 1 else None}[turn]
                if jo is not None:
                    p0, p1 = leg.at(leg.lo, rd.offset(j)), legs[ko].at(legs[ko].lo, -ro.offset(jo))
                    out.append((k, j, ko, jo, turn, _hermite(p0, -leg.u, p1, legs[ko].u)))
    return out


def _set_lengths(rng, legs: list[_Leg], conn: list[tuple]) -> None:
    """Leg lengths so that the map has ~11.5k-17.5k points (WOMD: ~10-30k)."""
    budget = rng.uniform(11500, 17500) - sum(len(c[-1]) for c in conn)
    jit = rng.uniform(0.85, 1.15, len(legs))
    per_m = sum(j * lg.road.polylines() for j, lg in zip(jit, legs)) / DS
    ell = float(np.clip(budget / per_m, 60.0, 300.0))
    for j, lg in zip(jit, legs):
        lg.hi = lg.lo + ell * j


# ------------------------------------------------------------------------------ map

class _Ids:
    """Increasing map feature ids with small gaps, like WOMD's."""

    def __init__(self, rng):
        self.gaps, self.k, self.next = rng.integers(1, 4, 256).tolist(), 0, int(rng.integers(1, 20))

    def __call__(self) -> int:
        v, self.k = self.next, self.k + 1
        self.next += self.gaps[self.k % 256]
        return v


@dataclass
class _Map:
    b: ScenarioBuilder
    fr: _Frame
    ids: _Ids
    rng: np.random.Generator

    def add(self, kind: int, sub: int, pts: np.ndarray, run=None) -> list[int]:
        """Add a local polyline [n, 2], split into runs of ``run`` points sharing end points."""
        world, n = self.fr.points(pts), len(pts)
        cuts = [0, n - 1]
        if run and n > run[1]:
            c = np.cumsum(self.rng.integers(run[0], run[1] + 1, n // run[0] + 1))
            cuts = [0, *c[c < n - run[0] // 2].tolist(), n - 1]
        out = []
        for a, z in zip(cuts[:-1], cuts[1:]):
            out.append(self.ids())
            self.b.polyline(kind, world[a:z + 1], sub, feature_id=out[-1])
        return out

    def polygon(self, kind: int, leg: _Leg, r0: float, r1: float, l0: float, l1: float) -> None:
        self.add(kind, 0, leg.at([r0, r0, r1, r1], [l0, l1, l1, l0]))


def _leg_map(mp: _Map, leg: _Leg, junction: bool) -> list[int]:
    """Lanes, lane lines and the centre of one leg; returns the id of each inbound lane's piece
    that ends at the stop line."""
    rd, m, rng = leg.road, leg.road.median, mp.rng
    up, down = _line(leg.lo, leg.hi), _line(leg.hi, leg.lo)
    stop_ids = []
    for j in range(rd.lanes + rd.bike):
        typ = int(LaneType.BIKE_LANE) if j == rd.lanes else rd.lane_type
        stop_ids.append(mp.add(MapKind.LANE, typ, leg.at(down, rd.offset(j)), LANE_RUN)[-1])
        mp.add(MapKind.LANE, typ, leg.at(up, -rd.offset(j)), LANE_RUN)
    line = lambda lat, typ, r=up: mp.add(MapKind.ROAD_LINE, typ, leg.at(r, lat), LINE_RUN)  # noqa: E731
    for side in (1, -1):
        for j in range(1, rd.lanes):
            if junction and side == 1:  # solid white before the stop line
                line(m + j * rd.width, 2, _line(leg.lo, leg.lo + 20))
                line(m + j * rd.width, 1, _line(leg.lo + 20, leg.hi))
            else:
                line(side * (m + j * rd.width), 1)
        if rd.bike:
            line(side * (m + rd.lanes * rd.width), 2)
        if rd.park > 1:
            line(side * rd.outer, 2)
        if m:
            line(side * m, 6)
    if not m:
        line(0.0, int(rng.choice([7, 6, 5, 4, 8], p=[0.5, 0.2, 0.1, 0.1, 0.1])))
    elif m >= 0.8:
        r = _line(leg.lo + 2, leg.hi)
        loop = np.concatenate([leg.at(r, -(m - 0.3)), leg.at(r[::-1], m - 0.3), leg.at(r[:1], -(m - 0.3))])
        mp.add(MapKind.ROAD_EDGE, int(RoadEdgeType.MEDIAN), loop, EDGE_RUN)
    return stop_ids


def _edges(mp: _Map, legs: list[_Leg]) -> None:
    """Road edges (curbs): one polyline between each pair of angularly adjacent legs, with a
    curb return at a corner, straight through where the gap is 180 degrees."""
    order = sorted(legs, key=lambda lg: lg.angle)
    for a, b in zip(order, order[1:] + order[:1]):
        ea, eb = a.road.edge, b.road.edge
        if abs((b.angle - a.angle) % TAU - np.pi / 2) < 0.1:
            rc = mp.rng.uniform(3.0, 8.0)
            ra, rb = eb + rc, ea + rc
        else:
            ra, rb = a.lo, b.lo
        pa, pb = a.at(_line(a.hi, ra), ea), b.at(_line(rb, b.hi), -eb)
        arc = _hermite(pa[-1], -a.u, pb[0], b.u)
        mp.add(MapKind.ROAD_EDGE, int(RoadEdgeType.BOUNDARY), np.concatenate([pa, arc[1:-1], pb]), EDGE_RUN)


def _extras(mp: _Map, kind: str, legs: list[_Leg], stop_legs: set[int]) -> None:
    """Crosswalks, stop signs, a speed bump and driveways (polygons of 4 corners)."""
    rng = mp.rng
    for k, leg in enumerate(legs):
        e = leg.road.edge
        if leg.crosswalk:
            mp.polygon(MapKind.CROSSWALK, leg, leg.lo - 5.5, leg.lo - 1.5, -e, e)
        if k in stop_legs:
            mp.add(MapKind.STOP_SIGN, 0, leg.at([leg.lo + 0.5], e + 0.5))
        if kind != "freeway" and rng.random() < 0.3:
            r = rng.uniform(leg.lo + 15, leg.hi - 10)
            side = rng.choice([-1, 1])
            mp.polygon(MapKind.DRIVEWAY, leg, r, r + 5, side * e, side * (e + 8))
    if kind == "arterial" and rng.random() < 0.4:
        leg = legs[1]
        r = rng.uniform(leg.lo + 20, leg.hi - 20)
        mp.polygon(MapKind.SPEED_BUMP, leg, r, r + 1.0, -leg.road.outer, leg.road.outer)


# ----------------------------------------------------------------------- lights

def _phases(rng) -> np.ndarray:
    """[2, 91] SignalState of the two groups: GO, 3 s CAUTION, 1 s all-STOP, then the other."""
    g0, g1 = rng.integers(120, 320, 2)
    cyc = g0 + g1 + 80
    pos = (np.arange(NUM_STEPS) + rng.integers(0, cyc)) % cyc
    p1 = pos - (g0 + 40)
    s0 = np.where(pos < g0, GO, np.where(pos < g0 + 30, CAUTION, STOP))
    s1 = np.where((p1 >= 0) & (p1 < g1), GO, np.where((p1 >= g1) & (p1 < g1 + 30), CAUTION, STOP))
    return np.stack([s0, s1])


def _control(mp: _Map, kind: str, legs: list[_Leg], inbound: list[tuple]) -> tuple:
    """Per inbound lane: control (0 none, 1 signal, 2 stop sign) and true signal states [n, 91];
    adds the reported signals (some UNKNOWN, some arrows, some seen late) to the builder."""
    rng = mp.rng
    signalised = rng.random() < {"cross": 0.85, "tee": 0.6, "arterial": 0.5, "freeway": 0.0}[kind]
    ph, arrows = _phases(rng), rng.random(2) < 0.5
    ctrl = np.zeros(len(inbound), int)
    state = np.full((len(inbound), NUM_STEPS), GO)
    for i, (k, j, _, _) in enumerate(inbound):
        if j == legs[k].road.lanes:
            continue  # bike lanes: uncontrolled
        if signalised:
            ctrl[i], state[i] = 1, ph[legs[k].group]
        elif kind == "cross" or (kind == "tee" and legs[k].group == 1):
            ctrl[i], state[i] = 2, STOP
    shown = np.flatnonzero(ctrl == 1)
    rep = state[shown].copy()
    left = np.array([inbound[i][1] == 0 and arrows[legs[inbound[i][0]].group] for i in shown], bool)
    rep[left] -= 3  # GO/CAUTION/STOP -> ARROW_GO/ARROW_CAUTION/ARROW_STOP
    rep[rng.random(len(shown)) < 0.25] = int(SignalState.UNKNOWN)
    first = np.where(rng.random(len(shown)) < 0.2, rng.integers(1, 40, len(shown)), 0)
    for t in range(NUM_STEPS):
        for row, i in enumerate(shown.tolist()):
            if t >= first[row]:
                mp.b.signal(t, inbound[i][2], int(rep[row, t]), inbound[i][3])
    return ctrl, state, {k for k, j, _, _ in (inbound[i] for i in np.flatnonzero(ctrl == 2))}


# ----------------------------------------------------------------------- routes

@dataclass
class _Routes:
    """Concatenated dense route polylines (local frame): points p [M, 2], unit tangents tan
    [M, 2], global arc length s [M] (route r spans base[r] .. base[r] + length[r]); per route
    the arc length of the stop line and of the junction exit (m), the inbound lane index, the
    turn, and the offset from lane centre to curb parking on the way in / out (NaN: none)."""

    p: np.ndarray
    tan: np.ndarray
    s: np.ndarray
    base: np.ndarray
    length: np.ndarray
    s_stop: np.ndarray
    s_exit: np.ndarray
    lane: np.ndarray
    turn: np.ndarray
    bike: np.ndarray
    curb: np.ndarray     # [R, 2]
    strip: np.ndarray    # [R, 2] bool: a parking strip (else a parking lot beyond the curb)


def _routes(mp: _Map, legs: list[_Leg], conn: list[tuple], lane_index: dict) -> _Routes:
    """Add the connector lanes and join inbound lane + connector + outbound lane per movement."""
    pts, rows = [], []
    for k, j, ko, jo, turn, c in conn:
        a, b = legs[k], legs[ko]
        mp.add(MapKind.LANE, int(LaneType.BIKE_LANE) if j == a.road.lanes else a.road.lane_type, c)
        pin = a.at(_line(a.hi, a.lo), a.road.offset(j))
        pout = b.at(_line(b.lo, b.hi), -b.road.offset(jo))
        pts.append(np.concatenate([pin, c[1:-1], pout]))
        curb = lambda lg, jj: (lg.road.outer + lg.road.park / 2 - lg.road.offset(jj)  # noqa: E731
                               if jj == lg.road.lanes - 1 else np.nan)
        rows.append((a.hi - a.lo, a.hi - a.lo + _length(c), lane_index[(k, j)], turn,
                     j == a.road.lanes, curb(a, j), curb(b, jo), a.road.park > 1, b.road.park > 1))
    seg = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in pts]
    length = np.array([s.sum() for s in seg])
    base = np.concatenate([[0.0], np.cumsum(length + 1.0)[:-1]])
    s = np.concatenate([b + np.concatenate([[0.0], np.cumsum(sg)]) for b, sg in zip(base, seg)])
    tan = np.concatenate([np.gradient(p, axis=0) for p in pts])
    tan /= np.linalg.norm(tan, axis=1, keepdims=True)
    r = list(zip(*rows))
    return _Routes(np.concatenate(pts), tan, s, base, length, np.array(r[0]), np.array(r[1]),
                   np.array(r[2]), np.array(r[3]), np.array(r[4], bool), np.array([r[5], r[6]]).T,
                   np.array([r[7], r[8]], bool).T)


def _length(c: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(c, axis=0), axis=1).sum())


# ----------------------------------------------------------------------- agents

_KEYS = ("route", "s0", "v0", "acc", "t_on", "vmax", "lat", "wander", "dh")


def _params(n: int, **kw) -> dict:
    """Route-agent parameters, each [n]: route index, arc length s0 (m) and speed v0 (m/s) at
    the current step, acceleration acc (m/s^2) from t_on (s), speed cap vmax, lateral offset
    lat (m, + = left), lane wander amplitude (m), heading offset dh (rad)."""
    return {k: np.broadcast_to(np.asarray(kw.get(k, 0.0), float), (n,)).copy() for k in _KEYS}


def _green_step(state: np.ndarray) -> float:
    go = np.flatnonzero(state[CURRENT_STEP:] == GO)
    return float(go[0]) if go.size else 1e3


def _queued(rng, rs: _Routes, n: int, ctrl, state, qn) -> dict:
    """Vehicles waiting at a red light or a stop sign, released in queue order."""
    cand = np.flatnonzero(~rs.bike & (ctrl[rs.lane] > 0) & (state[rs.lane, CURRENT_STEP] != GO))
    route = rng.choice(cand, n) if cand.size else np.zeros(0, int)
    keep, s0, t_on = [], [], []
    for i, r in enumerate(route.tolist()):
        q = qn[rs.lane[r]]
        if q < 8:
            keep.append(i)
            qn[rs.lane[r]] += 1
            s0.append(rs.s_stop[r] - 3.0 - 7.5 * q)
            go = _green_step(state[rs.lane[r]]) / 10 + 1.0 if ctrl[rs.lane[r]] == 1 else rng.uniform(0.5, 3)
            t_on.append(go + (1.2 if ctrl[rs.lane[r]] == 1 else 2.5) * q)
    route, m = route[keep], len(keep)
    vmax = np.where(rs.turn[route] > 0, rng.uniform(5, 7, m), rng.uniform(9, 15, m))
    return _params(m, route=route, s0=s0, acc=rng.uniform(1.5, 2.5, m), t_on=t_on, vmax=vmax,
                   lat=rng.normal(0, 0.15, m), wander=rng.uniform(0, 0.25, m))


def _movers(rng, rs: _Routes, n: int, fwy: bool, ctrl, state, qn) -> dict:
    """Lane-following vehicles (the first is the SDC, approaching the junction); those heading
    for a red light or a stop sign brake to stop behind the queue."""
    car = np.flatnonzero(~rs.bike)
    w = np.where(rs.turn[car] == 0, 1.0, 0.6)
    route = rng.choice(car, n, p=w / w.sum())
    s_stop = rs.s_stop[route]
    s0 = rng.uniform(np.maximum(s_stop - 85, -15.0), np.minimum(rs.length[route], rs.s_exit[route] + 85))
    s0[0] = s_stop[0] - rng.uniform(5, 40)
    v0 = rng.uniform(18, 27, n) if fwy else rng.uniform(4, 15, n)
    v0 = np.where(rs.turn[route] > 0, np.minimum(v0, rng.uniform(3, 7, n)), v0)
    acc = np.clip(rng.normal(0, 0.6, n), -3, 2)
    vmax = np.minimum(v0 * rng.uniform(1.0, 1.3, n), 28.0 if fwy else 20.0)
    lane = rs.lane[route]
    red = (ctrl[lane] > 0) & (state[lane, CURRENT_STEP] != GO) & (s0 < s_stop - 3)
    for i in np.flatnonzero(red).tolist():
        stop = s_stop[i] - 3.0 - 7.5 * qn[lane[i]]
        qn[lane[i]] += 1
        s0[i] = min(s0[i], stop - v0[i] ** 2 / 8)   # decelerate at most 4 m/s^2
        acc[i] = -v0[i] ** 2 / (2 * (stop - s0[i]))
        vmax[i] = v0[i] - 1.1 * acc[i]
    return _params(n, route=route, s0=s0, v0=v0, acc=acc, t_on=-2.0, vmax=vmax,
                   lat=rng.normal(0, 0.15, n), wander=rng.uniform(0, 0.25, n))


def _parked(rng, rs: _Routes, n: int) -> dict:
    """Parked vehicles: in the parking strip along the curb, or in lots beyond it."""
    cand = np.argwhere(np.isfinite(rs.curb))
    route, side = cand[rng.integers(0, len(cand), n)].T
    s_in = rng.uniform(np.maximum(rs.s_stop[route] - 85, 0), rs.s_stop[route] - 12)
    s_out = rng.uniform(rs.s_exit[route] + 12, np.minimum(rs.length[route], rs.s_exit[route] + 85))
    strip = rs.strip[route, side]
    lat = -(rs.curb[route, side] + np.where(strip, 0.0, rng.uniform(4, 15, n)))
    dh = np.where(strip, np.pi * (rng.random(n) < 0.1), np.pi / 2 * rng.choice([-1, 1], n))
    return _params(n, route=route, s0=np.where(side == 0, s_in, s_out), lat=lat, dh=dh)


def _cyclists(rng, rs: _Routes, n: int) -> dict:
    """Cyclists on bike lanes, or at the right of the outer lane (3-7 m/s)."""
    bike = np.flatnonzero(rs.bike)
    cand = bike if bike.size else np.flatnonzero(np.isfinite(rs.curb[:, 0]))
    route = rng.choice(cand, n)
    s0 = rng.uniform(np.maximum(rs.s_stop[route] - 70, 0), np.minimum(rs.length[route], rs.s_exit[route] + 70))
    v0 = rng.uniform(3, 7, n)
    return _params(n, route=route, s0=s0, v0=v0, acc=rng.normal(0, 0.2, n), t_on=-2.0, vmax=v0 * 1.2,
                   lat=(0.0 if bike.size else -1.2) + rng.normal(0, 0.1, n), wander=rng.uniform(0, 0.3, n))


def _static(rng, rs: _Routes, n: int) -> dict:
    """OTHER / UNSET objects (cones, debris) on or beside the inbound lanes."""
    route = rng.choice(np.flatnonzero(~rs.bike), n)
    s0 = rng.uniform(np.maximum(rs.s_stop[route] - 60, 0), rs.s_stop[route] - 5)
    return _params(n, route=route, s0=s0, lat=rng.uniform(-2.5, 2.5, n), dh=rng.uniform(-np.pi, np.pi, n))


def _arc(p: dict) -> np.ndarray:
    """Arc length [n, 91] (m) of route agents: speed v0 at the current step, changed by acc
    from t_on on, clipped to [0, vmax]."""
    t_on = p["t_on"][:, None]
    v = np.clip(p["v0"][:, None] + p["acc"][:, None] * (np.maximum(T_S, t_on) - np.maximum(t_on, 0)),
                0, p["vmax"][:, None])
    s = np.concatenate([np.zeros((len(v), 1)), np.cumsum((v[:, 1:] + v[:, :-1]) * 0.05, axis=1)], 1)
    return s - s[:, CURRENT_STEP:CURRENT_STEP + 1] + p["s0"][:, None]


def _follow(rng, rs: _Routes, p: dict, s: np.ndarray):
    """Positions [n, 91, 2], headings [n, 91] (local frame) at arc lengths s [n, 91], and
    whether s lies on the route (before the start / after the end: not yet / no longer seen)."""
    route = p["route"].astype(int)
    length = rs.length[route][:, None]
    g = rs.base[route][:, None] + np.clip(s, 0, length)
    i = np.clip(np.searchsorted(rs.s, g, side="right"), 1, len(rs.s) - 1)
    w = np.clip((g - rs.s[i - 1]) / np.maximum(rs.s[i] - rs.s[i - 1], 1e-9), 0, 1)[..., None]
    tg = rs.tan[i - 1] * (1 - w) + rs.tan[i] * w
    tg /= np.linalg.norm(tg, axis=-1, keepdims=True)
    wave = np.sin(TAU * s / rng.uniform(40, 120, (len(s), 1)) + rng.uniform(0, TAU, (len(s), 1)))
    lat = p["lat"][:, None] + p["wander"][:, None] * wave
    xy = rs.p[i - 1] * (1 - w) + rs.p[i] * w + lat[..., None] * np.stack([-tg[..., 1], tg[..., 0]], -1)
    return xy, np.arctan2(tg[..., 1], tg[..., 0]) + p["dh"][:, None], (s >= 0) & (s <= length)


def _pedestrians(rng, legs: list[_Leg], n: int):
    """Pedestrians walking along sidewalks (0.6-1.8 m/s), across crosswalks, or standing:
    positions [n, 91, 2] and headings [n, 91] in the local frame."""
    k = rng.integers(0, len(legs), n)
    u = np.array([lg.u for lg in legs])[k]
    nn = np.array([lg.n for lg in legs])[k]
    lo, edge = np.array([lg.lo for lg in legs])[k], np.array([lg.road.edge for lg in legs])[k]
    mode = rng.choice(3, n, p=[0.55, 0.25, 0.2])       # 0 along, 1 across, 2 standing
    mode[(mode == 1) & ~np.array([lg.crosswalk for lg in legs])[k]] = 0
    cross = mode == 1
    r = np.where(cross, lo - 3.5 + rng.uniform(-1.2, 1.2, n), rng.uniform(lo - 5, lo + 60))
    lat = np.where(cross, rng.uniform(-edge, edge), rng.choice([-1, 1], n) * (edge + rng.uniform(1, 3.5, n)))
    d = np.where(cross[:, None], nn, u) * rng.choice([-1, 1], (n, 1))
    speed = np.where(mode == 2, 0.0, rng.uniform(0.6, 1.8, n))
    xy = (r[:, None] * u + lat[:, None] * nn)[:, None] + (speed[:, None] * T_S[None])[..., None] * d[:, None]
    h = np.where(mode == 2, rng.uniform(-np.pi, np.pi, n), np.arctan2(d[:, 1], d[:, 0]))
    return xy, np.repeat(h[:, None], NUM_STEPS, 1)


def _sizes(rng, types: np.ndarray, fwy: bool) -> np.ndarray:
    """Length, width, height [n, 3] (m) per object type; some trucks and buses."""
    n = len(types)
    truck = rng.random(n) < (0.15 if fwy else 0.07)
    car = np.stack([np.clip(rng.normal(4.7, 0.35, n), 3.8, 5.6), rng.uniform(1.8, 2.2, n), rng.uniform(1.4, 1.9, n)], 1)
    big = np.stack([rng.uniform(6.5, 12, n), rng.uniform(2.3, 2.6, n), rng.uniform(2.8, 3.8, n)], 1)
    ped = np.stack([rng.uniform(0.5, 1.0, n), rng.uniform(0.5, 1.0, n), rng.uniform(1.5, 1.9, n)], 1)
    cyc = np.stack([rng.normal(1.8, 0.08, n), rng.uniform(0.6, 0.9, n), rng.uniform(1.6, 1.8, n)], 1)
    obj = rng.uniform([0.3, 0.3, 0.5], [1.0, 1.0, 1.2], (n, 3))
    t = types[:, None]
    return np.where(t == VEH, np.where(truck[:, None], big, car), np.where(t == PED, ped, np.where(t == CYC, cyc, obj)))


def _validity(rng, on_route: np.ndarray, near: np.ndarray) -> np.ndarray:
    """bool [n, 91]: a random window (30 % of tracks: all steps), occlusion gaps of 1-3 steps
    (15 % of tracks), on the route and within sensor range of the SDC."""
    n, t = len(on_route), np.arange(NUM_STEPS)
    span = rng.integers(3, NUM_STEPS + 1, n)
    start = rng.integers(0, NUM_STEPS - span + 1)
    win = (rng.random(n) < 0.3)[:, None] | ((t >= start[:, None]) & (t < (start + span)[:, None]))
    g0, gl = rng.integers(0, NUM_STEPS, (n, 4)), rng.integers(1, 4, (n, 4))
    on = (rng.random((n, 4)) < 0.5) & (rng.random((n, 1)) < 0.15)
    gap = (on[..., None] & (t >= g0[..., None]) & (t < (g0 + gl)[..., None])).any(1)
    return win & ~gap & on_route & near
