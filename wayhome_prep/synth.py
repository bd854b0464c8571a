"""Deterministic synthetic WOMD scenarios, for ``make demo``, tests and benchmarks.

Each scenario depends only on ``(seed, index)``. It is laid out in a *local frame* (metres, the
junction at the origin, the main road along x), then optionally bent (radius >= 500 m), rotated
and translated to WOMD-like world coordinates (x, y ~ U(-8000, 8000) m, z ~ U(-200, 200) m).
Layouts: a 4-way intersection of two multi-lane roads, a T-junction, an arterial with a
mid-block crossing, a freeway; right-hand traffic. Vehicles follow *routes* (inbound lane,
connector, outbound lane) with kinematic speed profiles, wait in queues at red lights and stop
signs, park along strips and in lots; pedestrians walk sidewalks and crosswalks. Positions
along each lane are claimed so that vehicles keep apart. Calibrated on the real records in
``shared/data/womd``: lanes are 10-40 m pieces sampled every 0.5 m, 10-20k map points, about
60 % of the states valid, every track within ~90 m of the SDC, sizes constant per track,
parked vehicles exactly still, velocities the backward differences of the positions.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass

import numpy as np

from .builder import ScenarioBuilder
from .errors import SettingsError
from .io.encode import encode_example, encode_scenario
from .io.tfrecord import write_records
from .scenario import Scenario
from .womd import (CURRENT_STEP, EXAMPLE_AGENT_SLOTS, NUM_STEPS, LaneType, MapKind, ObjectType,
                   RoadEdgeType, SignalState)

DS = 0.5                                              # map sample spacing (m)
TAU = 2 * np.pi
T_S = (np.arange(NUM_STEPS) - CURRENT_STEP) / 10.0    # time of each step from the current one (s)
BIKE_W = 1.6                                          # bike lane width (m)
LANE_RUN, LINE_RUN, EDGE_RUN = (20, 80), (40, 160), (80, 400)   # points per map feature
GO, CAUTION, STOP = int(SignalState.GO), int(SignalState.CAUTION), int(SignalState.STOP)
VEH, PED, CYC = int(ObjectType.VEHICLE), int(ObjectType.PEDESTRIAN), int(ObjectType.CYCLIST)
_T = np.linspace(0, 1, 48)[:, None]
_HERMITE = np.hstack([2 * _T**3 - 3 * _T**2 + 1, _T**3 - 2 * _T**2 + _T, 3 * _T**2 - 2 * _T**3, _T**3 - _T**2])


# ------------------------------------------------------------------------- geometry

@dataclass(frozen=True)
class _Frame:
    """Local (m) -> world: bend with curvature kappa (1/m), rotate by yaw (rad), translate by
    origin (x, y, z; m). The ground is the plane z = origin_z + local_xy . grade."""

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

    def points(self, p: np.ndarray) -> np.ndarray:
        """[n, 2] local -> [n, 3] world on the ground."""
        return np.concatenate([self.xy(p), (self.origin[2] + p @ self.grade)[:, None]], 1)

    def heading(self, h: np.ndarray, p: np.ndarray) -> np.ndarray:
        return h + self.yaw + self.kappa * p[..., 0]


def _line(a: float, b: float) -> np.ndarray:
    """Distances from a to b (m), every DS metres."""
    return np.linspace(a, b, max(2, int(round(abs(b - a) / DS)) + 1))


def _hermite(p0, d0, p1, d1) -> np.ndarray:
    """Cubic Hermite curve from p0 (unit direction d0) to p1 (d1), resampled every DS m: [n, 2]."""
    turn = abs((np.arctan2(d1[1], d1[0]) - np.arctan2(d0[1], d0[0]) + np.pi) % TAU - np.pi)
    m = np.linalg.norm(p1 - p0) * (1 + 0.17 * turn / (np.pi / 2))  # ~ a circular arc at 90 deg
    return _resample(_HERMITE @ np.stack([p0, m * d0, p1, m * d1]))


def _resample(c: np.ndarray) -> np.ndarray:
    """A polyline [n, 2] resampled at equal arc-length steps of about DS m."""
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(c, axis=0), axis=1))])
    q = np.linspace(0, s[-1], max(2, int(round(s[-1] / DS)) + 1))
    return np.stack([np.interp(q, s, c[:, 0]), np.interp(q, s, c[:, 1])], 1)


@dataclass
class _Road:
    """Cross-section (m): lanes per direction, lane width, median half-width, a bike lane,
    the parking strip (curb offset beyond the outer lane line; < 1: none), the lane type."""

    lanes: int
    width: float
    median: float
    bike: bool
    park: float
    lane_type: int

    def offset(self, j: int) -> float:
        """Lateral offset of lane j's centre from the road centre (j == lanes: the bike lane)."""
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
        """Leg-long polylines of one leg (lanes, lines, edges), for the point budget."""
        m = self.median
        return 4 * self.lanes + 4 * self.bike + 2 * (self.park > 1) + (2 if m else 1) + 2 * (m >= 0.8)


@dataclass
class _Leg:
    """One arm of the junction, pointing away from the centre at ``angle`` (rad); lanes run
    from ``lo`` (the stop line) to ``hi`` (m from the centre), inbound ones on the +n side."""

    angle: float
    road: _Road
    lo: float
    group: int            # signal group: 0 main road, 1 crossing road
    crosswalk: bool
    hi: float = 0.0

    def __post_init__(self):
        self.u = np.array([np.cos(self.angle), np.sin(self.angle)])
        self.n = np.array([-self.u[1], self.u[0]])

    def at(self, r, lat) -> np.ndarray:
        """Local points [..., 2] at distance r along the leg and lateral offset lat (m)."""
        return np.asarray(r, float)[..., None] * self.u + np.asarray(lat, float)[..., None] * self.n


# --------------------------------------------------------------------------- layout

def _road(rng, kind: str, lanes: int, width: float) -> _Road:
    fwy = kind == "freeway"
    median = rng.uniform(1.5, 4.0) if fwy else (rng.uniform(0.8, 2.5) if rng.random() < 0.3 else 0.0)
    park = 0.3 if fwy or rng.random() < 0.5 else rng.uniform(2.2, 2.6)
    return _Road(int(lanes), width, median, bool(not fwy and rng.random() < 0.25), park,
                 int(LaneType.FREEWAY if fwy else LaneType.SURFACE_STREET))


def _layout(rng) -> tuple[str, list[_Leg]]:
    """The layout kind and its legs (lengths not yet set)."""
    kind = str(rng.choice(["cross", "tee", "arterial", "freeway"], p=[0.4, 0.25, 0.25, 0.1]))
    w = rng.uniform(3.3, 3.9)
    if kind in ("arterial", "freeway"):
        main = _road(rng, kind, rng.choice([2, 3, 4], p=[0.2, 0.5, 0.3]) + (kind == "freeway"), w)
        lo = rng.uniform(3.0, 4.0) if kind == "arterial" else 1.0
        return kind, [_Leg(0.0, main, lo, 0, kind == "arterial"), _Leg(np.pi, main, lo, 0, False)]
    main = _road(rng, kind, rng.choice([2, 3]), w)
    side = _road(rng, kind, rng.choice([1, 2, 3], p=[0.3, 0.4, 0.3]) if kind == "cross" else rng.choice([1, 2]), w)
    quads = [0, 1, 2, 3] if kind == "cross" else [0, 2, 3]
    return kind, [_Leg(q * np.pi / 2, (main, side)[q % 2], (side, main)[q % 2].edge + rng.uniform(6, 8),
                       q % 2, True) for q in quads]


def _connectors(legs: list[_Leg]) -> list[tuple]:
    """(leg in, lane in, leg out, lane out, turn, local points [n, 2]) of every movement
    through the junction; turn 0 straight, 1 left, 2 right."""
    quad = {int(round(lg.angle / (np.pi / 2))): i for i, lg in enumerate(legs)}
    out = []
    for k, a in enumerate(legs):
        for j in range(a.road.lanes + a.road.bike):
            for turn, dq in ((0, 2), (1, -1), (2, 1)):
                ko = quad.get((int(round(a.angle / (np.pi / 2))) + dq) % 4)
                if ko is None:
                    continue
                b = legs[ko].road
                if j == a.road.lanes:  # bike lane: straight on only
                    jo = b.lanes if turn == 0 and b.bike else None
                else:  # left turns from the inner lane, right turns from the outer one
                    last = b.lanes - 1 if j == a.road.lanes - 1 else None
                    jo = (min(j, b.lanes - 1), 0 if j == 0 else None, last)[turn]
                if jo is not None:
                    p0, p1 = a.at(a.lo, a.road.offset(j)), legs[ko].at(legs[ko].lo, -b.offset(jo))
                    out.append((k, j, ko, jo, turn, _hermite(p0, -a.u, p1, legs[ko].u)))
    return out


def _set_lengths(rng, legs: list[_Leg], conn: list[tuple]) -> None:
    """Leg lengths (60-300 m) for a map of ~11.5k-17.5k points (WOMD: ~10-30k)."""
    budget = rng.uniform(11500, 17500) - sum(len(c[-1]) for c in conn)
    jit = rng.uniform(0.85, 1.15, len(legs))
    ell = float(np.clip(budget * DS / sum(j * lg.road.polylines() for j, lg in zip(jit, legs)), 60, 300))
    for j, lg in zip(jit, legs):
        lg.hi = lg.lo + ell * j


# ------------------------------------------------------------------------------ map

class _Map:
    """Collects map features in the local frame; ``flush`` adds them in world coordinates."""

    def __init__(self, b: ScenarioBuilder, fr: _Frame, rng):
        self.b, self.fr, self.rng = b, fr, rng
        self.ids = iter((int(rng.integers(1, 20)) + np.cumsum(rng.integers(1, 4, 4096))).tolist())
        self.pts: list[np.ndarray] = []
        self.feats: list[tuple[int, int, int, int, int]] = []  # id, kind, subtype, start, stop
        self.size = 0

    def add(self, kind: int, sub: int, pts: np.ndarray, run=None) -> list[int]:
        """Add a polyline [n, 2], cut into features of ``run`` points that share end points."""
        n, cuts, out = len(pts), [0, len(pts) - 1], []
        if run and n > run[1]:
            c = np.cumsum(self.rng.integers(run[0], run[1] + 1, n // run[0] + 1))
            cuts = [0, *c[c < n - run[0] // 2].tolist(), n - 1]
        for a, z in zip(cuts[:-1], cuts[1:]):
            out.append(next(self.ids))
            self.feats.append((out[-1], int(kind), int(sub), self.size + a, self.size + z + 1))
        self.pts.append(pts)
        self.size += n
        return out

    def polygon(self, kind: int, leg: _Leg, r0: float, r1: float, l0: float, l1: float) -> None:
        self.add(kind, 0, leg.at([r0, r0, r1, r1], [l0, l1, l1, l0]))

    def flush(self) -> None:
        world = self.fr.points(np.concatenate(self.pts))
        for fid, kind, sub, a, z in self.feats:
            self.b.polyline(kind, world[a:z], sub, feature_id=fid)


def _leg_map(mp: _Map, leg: _Leg, junction: bool) -> list[int]:
    """Lanes, lane lines and centre line of one leg; returns, per inbound lane, the id of the
    lane piece ending at the stop line."""
    rd, m = leg.road, leg.road.median
    up, stop_ids = _line(leg.lo, leg.hi), []
    for j in range(rd.lanes + rd.bike):
        typ = int(LaneType.BIKE_LANE) if j == rd.lanes else rd.lane_type
        stop_ids.append(mp.add(MapKind.LANE, typ, leg.at(up[::-1], rd.offset(j)), LANE_RUN)[-1])
        mp.add(MapKind.LANE, typ, leg.at(up, -rd.offset(j)), LANE_RUN)
    line = lambda lat, typ, r=up: mp.add(MapKind.ROAD_LINE, typ, leg.at(r, lat), LINE_RUN)  # noqa: E731
    for side in (1, -1):
        for j in range(1, rd.lanes):
            if junction and side == 1:  # solid white before the stop line
                line(m + j * rd.width, 2, _line(leg.lo, leg.lo + 20))
            line(side * (m + j * rd.width), 1, _line(leg.lo + 20, leg.hi) if junction and side == 1 else up)
        for on, lat in ((rd.bike, m + rd.lanes * rd.width), (rd.park > 1, rd.outer)):
            if on:
                line(side * lat, 2)
        if m:
            line(side * m, 6)
    if not m:
        line(0.0, int(mp.rng.choice([7, 6, 5, 4, 8], p=[0.5, 0.2, 0.1, 0.1, 0.1])))
    elif m >= 0.8:
        r = _line(leg.lo + 2, leg.hi)
        loop = np.concatenate([leg.at(r, -(m - 0.3)), leg.at(r[::-1], m - 0.3), leg.at(r[:1], -(m - 0.3))])
        mp.add(MapKind.ROAD_EDGE, int(RoadEdgeType.MEDIAN), loop, EDGE_RUN)
    return stop_ids


def _edges(mp: _Map, legs: list[_Leg]) -> None:
    """Curbs: one polyline between each pair of angularly adjacent legs, with a curb return
    (radius 3-8 m) at a corner, straight on where the gap is 180 degrees."""
    order = sorted(legs, key=lambda lg: lg.angle)
    for a, b in zip(order, order[1:] + order[:1]):
        ea, eb = a.road.edge, b.road.edge
        corner = abs((b.angle - a.angle) % TAU - np.pi / 2) < 0.1
        rc = mp.rng.uniform(3.0, 8.0)
        pa = a.at(_line(a.hi, eb + rc if corner else a.lo), ea)
        pb = b.at(_line(ea + rc if corner else b.lo, b.hi), -eb)
        arc = _hermite(pa[-1], -a.u, pb[0], b.u)
        mp.add(MapKind.ROAD_EDGE, int(RoadEdgeType.BOUNDARY), np.concatenate([pa, arc[1:-1], pb]), EDGE_RUN)


def _extras(mp: _Map, kind: str, legs: list[_Leg], stop_legs: set[int]) -> None:
    """Crosswalks, stop signs, driveways and a speed bump (polygons of 4 corners)."""
    rng = mp.rng
    for k, leg in enumerate(legs):
        e = leg.road.edge
        if leg.crosswalk:
            mp.polygon(MapKind.CROSSWALK, leg, leg.lo - 5.5, leg.lo - 1.5, -e, e)
        if k in stop_legs:
            mp.add(MapKind.STOP_SIGN, 0, leg.at([leg.lo + 0.5], e + 0.5))
        if kind != "freeway" and rng.random() < 0.3:
            r, side = rng.uniform(leg.lo + 15, leg.hi - 10), rng.choice([-1, 1])
            mp.polygon(MapKind.DRIVEWAY, leg, r, r + 5, side * e, side * (e + 8))
    if kind == "arterial" and rng.random() < 0.4:
        leg = legs[1]
        r = rng.uniform(leg.lo + 20, leg.hi - 20)
        mp.polygon(MapKind.SPEED_BUMP, leg, r, r + 1.0, -leg.road.outer, leg.road.outer)


def _control(mp: _Map, kind: str, legs: list[_Leg], inbound: list[tuple]) -> tuple:
    """Per inbound lane: control (0 none, 1 signal, 2 stop sign) and true signal state [n, 91].
    The two signal groups alternate GO, 3 s CAUTION, 1 s all-STOP. Adds the signals as a
    perception system reports them (some UNKNOWN, arrows on left-turn lanes, some seen late)."""
    rng = mp.rng
    signalised = rng.random() < {"cross": 0.85, "tee": 0.6, "arterial": 0.5, "freeway": 0.0}[kind]
    g0, g1 = rng.integers(120, 320, 2)
    pos = (np.arange(NUM_STEPS) + rng.integers(0, g0 + g1 + 80)) % (g0 + g1 + 80)
    p1 = pos - (g0 + 40)
    phase = np.stack([np.where(pos < g0, GO, np.where(pos < g0 + 30, CAUTION, STOP)),
                      np.where((p1 >= 0) & (p1 < g1), GO, np.where((p1 >= g1) & (p1 < g1 + 30), CAUTION, STOP))])
    ctrl, state = np.zeros(len(inbound), int), np.full((len(inbound), NUM_STEPS), GO)
    for i, (k, j, _, _) in enumerate(inbound):
        if j < legs[k].road.lanes and signalised:  # bike lanes are uncontrolled
            ctrl[i], state[i] = 1, phase[legs[k].group]
        elif j < legs[k].road.lanes and (kind == "cross" or (kind == "tee" and legs[k].group == 1)):
            ctrl[i], state[i] = 2, STOP
    shown = np.flatnonzero(ctrl == 1)
    rep = state[shown].copy()
    arrows = rng.random(2) < 0.5
    rep[[inbound[i][1] == 0 and arrows[legs[inbound[i][0]].group] for i in shown]] -= 3  # ARROW_*
    rep[rng.random(len(shown)) < 0.25] = int(SignalState.UNKNOWN)
    first = np.where(rng.random(len(shown)) < 0.2, rng.integers(1, 40, len(shown)), 0).tolist()
    for t in range(NUM_STEPS):
        for row, i in enumerate(shown.tolist()):
            if t >= first[row]:
                mp.b.signal(t, inbound[i][2], int(rep[row, t]), inbound[i][3])
    return ctrl, state, {inbound[i][0] for i in np.flatnonzero(ctrl == 2)}


@dataclass
class _Routes:
    """Movements (local frame), each resampled uniformly (step [R] ~ DS m) and concatenated:
    pt [M, 4] = x, y and unit tangent; route r holds points start[r] .. start[r] + count[r] - 1,
    sr [M] their arc length (m) along it. Per route: length, arc length of the stop line and
    of the junction exit (m), inbound lane index, outbound lane key, turn, bike flag; curb,
    edge [R, 2]: lateral distance (m) from the lane centre to the parking strip's centre and
    to the road edge on the way in / out (NaN: not the outer lane; equal: no strip); win
    [R, 2]: the arc lengths in sensor range of the SDC (set once the SDC is placed)."""

    pt: np.ndarray
    start: np.ndarray
    count: np.ndarray
    step: np.ndarray
    sr: np.ndarray
    length: np.ndarray
    s_stop: np.ndarray
    s_exit: np.ndarray
    lane: np.ndarray
    exit: np.ndarray
    turn: np.ndarray
    bike: np.ndarray
    curb: np.ndarray
    edge: np.ndarray
    win: np.ndarray | None = None

    def at(self, route: np.ndarray, s: np.ndarray) -> np.ndarray:
        """x, y, unit tangent [..., 4] at arc lengths s (clipped to the route) along routes."""
        u = np.clip(s, 0, self.length[route]) / self.step[route]
        k = np.minimum(u.astype(int), self.count[route] - 2)
        w = (u - k)[..., None]
        lo = self.pt[self.start[route] + k]
        return lo + (self.pt[self.start[route] + k + 1] - lo) * w

    def near(self, xy: np.ndarray, radius: float) -> np.ndarray:
        """[R, 2]: per route, the range of arc lengths (m) of its points within radius of xy."""
        d = np.hypot(self.pt[:, 0] - xy[0], self.pt[:, 1] - xy[1]) < radius
        return np.stack([np.minimum.reduceat(np.where(d, self.sr, np.inf), self.start),
                         np.maximum.reduceat(np.where(d, self.sr, -np.inf), self.start)], 1)


def _routes(mp: _Map, legs: list[_Leg], conn: list[tuple], lane_index: dict) -> _Routes:
    """Add the connector lanes; join inbound lane + connector + outbound lane per movement."""
    pts, rows = [], []
    def curb(lg: _Leg, j: int, park: float) -> float:
        return lg.road.outer + park - lg.road.offset(j) if j == lg.road.lanes - 1 else np.nan

    for k, j, ko, jo, turn, c in conn:
        a, b = legs[k], legs[ko]
        mp.add(MapKind.LANE, int(LaneType.BIKE_LANE) if j == a.road.lanes else a.road.lane_type, c)
        p = _resample(np.concatenate([a.at(_line(a.hi, a.lo), a.road.offset(j)), c[1:-1],
                                      b.at(_line(b.lo, b.hi), -b.road.offset(jo))]))
        pts.append(np.concatenate([p, np.gradient(p, axis=0)], 1))
        inner = float(np.linalg.norm(np.diff(c, axis=0), axis=1).sum())
        rows.append((np.linalg.norm(p[1] - p[0]) * (len(p) - 1), a.hi - a.lo, a.hi - a.lo + inner,
                     lane_index[(k, j)], 8 * ko + jo, turn, j == a.road.lanes, curb(a, j, a.road.park / 2),
                     curb(b, jo, b.road.park / 2), curb(a, j, a.road.park), curb(b, jo, b.road.park)))
    pt = np.concatenate(pts)
    pt[:, 2:] /= np.hypot(pt[:, 2], pt[:, 3])[:, None]
    r = [np.array(col) for col in zip(*rows)]
    count = np.array([len(p) for p in pts])
    step = r[0] / (count - 1)
    return _Routes(pt, np.concatenate([[0], np.cumsum(count)[:-1]]), count, step,
                   np.concatenate([np.arange(c) * h for c, h in zip(count, step)]), r[0], r[1], r[2], r[3], r[4],
                   r[5], r[6].astype(bool), np.stack([r[7], r[8]], 1), np.stack([r[9], r[10]], 1))


def _map(rng, b: ScenarioBuilder):
    """Lay out the whole map and add it to the builder; returns what the agents need."""
    kind, legs = _layout(rng)
    bent = rng.random() < (0.5 if kind in ("arterial", "freeway") else 0.15)
    kappa = float(rng.choice([-1, 1]) * rng.uniform(1 / 2000, 1 / 500)) if bent else 0.0
    fr = _Frame(kappa, rng.uniform(-np.pi, np.pi), rng.uniform([-8000, -8000, -200], [8000, 8000, 200]),
                rng.uniform(-0.01, 0.01, 2))
    conn = _connectors(legs)
    _set_lengths(rng, legs, conn)
    mp, inbound = _Map(b, fr, rng), []  # inbound: (leg, lane, lane id at the stop line, stop point)
    for k, leg in enumerate(legs):
        for j, fid in enumerate(_leg_map(mp, leg, kind in ("cross", "tee"))):
            inbound.append((k, j, fid, tuple(fr.points(leg.at([leg.lo], leg.road.offset(j)))[0].tolist())))
    _edges(mp, legs)
    rs = _routes(mp, legs, conn, {(k, j): i for i, (k, j, _, _) in enumerate(inbound)})
    ctrl, state, stop_legs = _control(mp, kind, legs, inbound)
    _extras(mp, kind, legs, stop_legs)
    mp.flush()
    return kind, legs, fr, rs, ctrl, state


# ----------------------------------------------------------------------- agents

_KEYS = ("route", "s0", "v0", "acc", "t_on", "vmax", "lat", "wander", "dh")


def _params(n: int, **kw) -> dict:
    """Route agents, each key [n]: route index, arc length s0 (m) and speed v0 (m/s) at the
    current step, acceleration acc (m/s^2) from time t_on (s), speed cap vmax (m/s), lateral
    offset lat (m, + = left), lane wander amplitude (m), heading offset dh (rad)."""
    return {k: np.broadcast_to(np.asarray(kw.get(k, 0.0), float), (n,)).copy() for k in _KEYS}


class _Slots:
    """Positions (m) taken along each physical lane or curb row, so vehicles keep apart. A
    route position counts on its inbound lane up to the junction exit, on its outbound lane
    after it; ``tag`` tells curb rows apart."""

    def __init__(self, rs: _Routes):
        self.s_exit, self.lane, self.exit = rs.s_exit.tolist(), rs.lane.tolist(), rs.exit.tolist()
        self.taken: dict[tuple, list[float]] = {}

    def claim(self, r: int, s: float, gap: float = 0.0, tag: int = 0, force: bool = False) -> bool:
        if s <= self.s_exit[r]:
            key, x = (tag, 0, self.lane[r]), s
        else:
            key, x = (tag, 1, self.exit[r]), s - self.s_exit[r]
        got = self.taken.setdefault(key, [])
        if not force and any(abs(x - y) < gap for y in got):
            return False
        got.append(x)
        return True


_TRIES = 8


def _place(rng, rs: _Routes, slots: _Slots, route: np.ndarray, lo, hi, n: int, gap, tag=0, w=None,
           force: bool = True) -> tuple:
    """Place n agents among the candidates (route [K], admissible arc lengths lo..hi [K],
    keeping ``gap`` m [K] from others with the same ``tag`` [K], weights w [K]), within the
    SDC's sensor range where the candidates allow: candidate indices [n], arc lengths [n] (m)
    and whether each found a free place (if not, it is placed anyway unless ``force`` is off)."""
    a, b = np.maximum(lo, rs.win[route, 0]), np.minimum(hi, rs.win[route, 1])
    ok = a < b
    a, b = (np.where(ok, a, lo), np.where(ok, b, hi))
    w = (np.ones(len(route)) if w is None else w) * (ok if ok.any() else 1)
    i = rng.choice(len(route), (n, _TRIES), p=w / w.sum())
    s = rng.uniform(a[i], b[i])
    gap, tag = np.broadcast_to(gap, route.shape)[i].tolist(), np.broadcast_to(tag, route.shape)[i].tolist()
    pick, free = np.full(n, _TRIES - 1), np.zeros(n, bool)
    for row, (rr, ss) in enumerate(zip(route[i].tolist(), s.tolist())):
        for k in range(_TRIES):
            if slots.claim(rr[k], ss[k], gap[row][k], tag[row][k]):
                pick[row], free[row] = k, True
                break
        else:
            if force:
                slots.claim(rr[-1], ss[-1], force=True)
    return i[np.arange(n), pick], s[np.arange(n), pick], free


def _red(ctrl, state, lane) -> np.ndarray:
    """Whether inbound lanes must stop at the current step (a signal not GO, or a stop sign)."""
    return (ctrl[lane] > 0) & (state[lane, CURRENT_STEP] != GO)


def _join_queue(rng, rs: _Routes, slots: _Slots, r: int, ctrl, state, qn) -> tuple | None:
    """Arc length (m) and release time (s) of the next place in the queue at route r's stop
    line (7.5 m apart; released in order once the light turns GO, or one by one at a stop
    sign); None if the queue is full or that place is out of the SDC's sensor range."""
    lane, q = rs.lane[r], qn[rs.lane[r]]
    s0 = rs.s_stop[r] - 3.0 - 7.5 * q
    if q >= 8 or s0 < rs.win[r, 0]:
        return None
    qn[lane] += 1
    slots.claim(r, s0, force=True)
    if ctrl[lane] == 2:
        return s0, rng.uniform(0.5, 3) + 2.5 * q
    green = np.flatnonzero(state[lane, CURRENT_STEP:] == GO)
    return s0, (green[0] / 10 + 1.0 if green.size else 100.0) + 1.2 * q


def _queued(rng, rs: _Routes, slots: _Slots, n: int, ctrl, state, qn) -> dict:
    """Vehicles waiting at red lights and stop signs."""
    cand = np.flatnonzero(~rs.bike & _red(ctrl, state, rs.lane))
    got = [(r, *q) for r in (rng.choice(cand, n).tolist() if cand.size else [])
           if (q := _join_queue(rng, rs, slots, r, ctrl, state, qn))]
    route, s0, t_on = (np.array(c) for c in zip(*got)) if got else (np.zeros(0, int),) * 3
    m = len(route)
    vmax = np.where(rs.turn[route] > 0, rng.uniform(5, 7, m), rng.uniform(9, 15, m))
    return _params(m, route=route, s0=s0, acc=rng.uniform(1.5, 2.5, m), t_on=t_on, vmax=vmax,
                   lat=rng.normal(0, 0.15, m), wander=rng.uniform(0, 0.25, m))


def _movers(rng, rs: _Routes, slots: _Slots, n: int, fwy: bool, ctrl, state, qn, sdc: tuple) -> dict:
    """Up to n lane-following vehicles at their lane's flow speed (fewer where the lanes are
    full), the first the SDC (route, arc length, release time if it waits first in a queue);
    those heading for a red light or a stop sign brake (<= 4 m/s^2) to stop behind the queue,
    or join it if already past its end."""
    car = np.flatnonzero(~rs.bike)
    i, s, free = _place(rng, rs, slots, car, np.maximum(rs.s_stop[car] - 55, -15.0),
                        np.minimum(rs.length[car], rs.s_exit[car] + 55), n - 1, 8.0,
                        w=np.where(rs.turn[car] == 0, 1.0, 0.6), force=False)
    route, s0 = np.concatenate([[sdc[0]], car[i[free]]]), np.concatenate([[sdc[1]], s[free]])
    n, t_on = len(route), np.full(len(route), -2.0)
    s_stop, lane, release = rs.s_stop[route], rs.lane[route], sdc[2]
    flow = rng.uniform(18, 27, lane.max() + 1) if fwy else rng.uniform(4, 15, lane.max() + 1)
    v0 = np.maximum(flow[lane] + rng.normal(0, 0.5, n), 2.0)
    v0 = np.where(rs.turn[route] > 0, np.minimum(v0, rng.uniform(3, 7, n)), v0)
    acc = np.clip(rng.normal(0, 0.6, lane.max() + 1)[lane] + rng.normal(0, 0.1, n), -3, 2)
    vmax = np.minimum(v0 * rng.uniform(1.0, 1.3, n), 28.0 if fwy else 20.0)
    if release is not None:
        v0[0], acc[0], t_on[0], vmax[0] = 0.0, rng.uniform(1.5, 2.5), release, max(vmax[0], 8.0)
    brake = _red(ctrl, state, lane) & (s0 < s_stop - 3)
    brake[0] &= release is None
    for i in np.flatnonzero(brake).tolist():
        gap = s_stop[i] - 3.0 - 7.5 * qn[lane[i]] - s0[i]
        if gap < 1.0:  # inside the queue: take its next place, else drive on past the junction
            q = _join_queue(rng, rs, slots, int(route[i]), ctrl, state, qn)
            s0[i], t_on[i] = q if q else (rs.s_exit[route[i]] + rng.uniform(5, 40), -2.0)
            v0[i], acc[i] = (0.0, 2.0) if q else (v0[i], acc[i])
            continue
        qn[lane[i]] += 1
        v0[i] = min(v0[i], np.sqrt(8 * gap))
        acc[i] = -v0[i] ** 2 / (2 * gap)
        vmax[i] = v0[i] - 1.1 * acc[i]
    return _params(n, route=route, s0=s0, v0=v0, acc=acc, t_on=t_on, vmax=vmax,
                   lat=rng.normal(0, 0.15, n), wander=rng.uniform(0, 0.25, n))


def _parked(rng, rs: _Routes, slots: _Slots, n: int) -> dict:
    """Parked vehicles (exactly still): along parking strips, and in lots of four rows
    (5.5 m apart, perpendicular to the road) beyond the sidewalks."""
    route, side = np.argwhere(np.isfinite(rs.curb)).T
    strip = rs.edge[route, side] - rs.curb[route, side] > 0.5
    k = len(route)
    route, side = np.tile(route, 5), np.tile(side, 5)
    row, lot = np.repeat([0, 0, 1, 2, 3], k), np.repeat([False, True, True, True, True], k)
    keep = lot | np.tile(strip, 5)
    route, side, row, lot = route[keep], side[keep], row[keep], lot[keep]
    lo = np.where(side == 0, np.maximum(rs.s_stop[route] - 55, 0), rs.s_exit[route] + 12)
    hi = np.where(side == 0, rs.s_stop[route] - 12, np.minimum(rs.length[route], rs.s_exit[route] + 55))
    i, s0, _ = _place(rng, rs, slots, route, lo, hi, n, np.where(lot, 2.8, 6.5), 1 + lot + row)
    route, side, row, lot = route[i], side[i], row[i], lot[i]
    lot_lat = rs.edge[route, side] + 5.0 + 5.5 * row + rng.uniform(-0.3, 0.3, n)
    lat = -np.where(lot, lot_lat, rs.curb[route, side])
    dh = np.where(lot, np.pi / 2 * rng.choice([-1, 1], n), np.pi * (rng.random(n) < 0.1))
    return _params(n, route=route, s0=s0, lat=lat, dh=dh)


def _cyclists(rng, rs: _Routes, slots: _Slots, n: int) -> dict:
    """Cyclists (3-7 m/s) on bike lanes, else at the right of the outer lane."""
    bike = np.flatnonzero(rs.bike)
    cand = bike if bike.size else np.flatnonzero(np.isfinite(rs.curb[:, 0]))
    i, s0, _ = _place(rng, rs, slots, cand, np.maximum(rs.s_stop[cand] - 50, 0),
                      np.minimum(rs.length[cand], rs.s_exit[cand] + 50), n, 8.0)
    v0 = rng.uniform(3, 7, n)
    return _params(n, route=cand[i], s0=s0, v0=v0, acc=rng.normal(0, 0.2, n), t_on=-2.0, vmax=v0 * 1.2,
                   lat=(0.0 if bike.size else -1.2) + rng.normal(0, 0.1, n), wander=rng.uniform(0, 0.3, n))


def _static(rng, rs: _Routes, slots: _Slots, n: int) -> dict:
    """OTHER / UNSET objects (cones, bins) standing just beyond the road edge."""
    route, side = np.argwhere(np.isfinite(rs.edge[:, :1])).T
    lo, hi = np.maximum(rs.s_stop[route] - 50, 0), rs.s_stop[route] - 5
    i, s0, _ = _place(rng, rs, slots, route, lo, hi, n, 2.0, 5)
    return _params(n, route=route[i], s0=s0, lat=-(rs.edge[route[i], 0] + rng.uniform(0.3, 1.2, n)),
                   dh=rng.uniform(-np.pi, np.pi, n))


def _follow(rng, rs: _Routes, p: dict) -> tuple:
    """Arc lengths [n, 91] (m; speed clip(v0 + acc * (t - t_on)+, 0, vmax)), the SDC (row 0)
    kept on its route; positions [n, 91, 2] and headings [n, 91] (local frame) there, and
    whether the arc length lies on the route (before / after it: not yet / no longer seen)."""
    t_on = p["t_on"][:, None]
    dv = p["acc"][:, None] * (np.maximum(T_S, t_on) - np.maximum(t_on, 0))
    v = np.clip(p["v0"][:, None] + dv, 0, p["vmax"][:, None])
    s = np.concatenate([np.zeros((len(v), 1)), np.cumsum((v[:, 1:] + v[:, :-1]) * 0.05, axis=1)], 1)
    s += p["s0"][:, None] - s[:, CURRENT_STEP:CURRENT_STEP + 1]
    route = p["route"].astype(int)
    length = rs.length[route][:, None]
    s0 = s[0, CURRENT_STEP]   # the SDC stays on its route: slow it down around its current place
    s[0] = s0 + (s[0] - s0) * min(1.0, (length[0, 0] - s0) / max(s[0, -1] - s0, 1e-6),
                                  s0 / max(s0 - s[0, 0], 1e-6))
    pt = rs.at(route[:, None], s)
    wave = np.sin(TAU * s / rng.uniform(40, 120, (len(s), 1)) + rng.uniform(0, TAU, (len(s), 1)))
    lat = p["lat"][:, None] + p["wander"][:, None] * wave   # wanders with distance, not time
    tn = np.hypot(pt[..., 2], pt[..., 3])
    xy = pt[..., :2] + (lat / tn)[..., None] * np.stack([-pt[..., 3], pt[..., 2]], -1)
    return xy, np.arctan2(pt[..., 3], pt[..., 2]) + p["dh"][:, None], (s >= 0) & (s <= length)


def _pedestrians(rng, legs: list[_Leg], n: int, sdc_xy: np.ndarray) -> tuple:
    """Pedestrians walking (0.6-1.8 m/s) along sidewalks or across crosswalks, or standing,
    preferably within 70 m of the SDC: local positions [n, 91, 2] and headings [n, 91]."""
    n, keep = 2 * n, n
    k = rng.integers(0, len(legs), n)
    u, nn = np.array([lg.u for lg in legs])[k], np.array([lg.n for lg in legs])[k]
    lo, edge = np.array([lg.lo for lg in legs])[k], np.array([lg.road.edge for lg in legs])[k]
    mode = rng.choice(3, n, p=[0.55, 0.25, 0.2])        # 0 along, 1 across, 2 standing
    mode[(mode == 1) & ~np.array([lg.crosswalk for lg in legs])[k]] = 0
    cross = mode == 1
    r = np.where(cross, lo - 3.5 + rng.uniform(-1.2, 1.2, n), rng.uniform(lo - 5, lo + 45))
    lat = np.where(cross, rng.uniform(-edge, edge), rng.choice([-1, 1], n) * (edge + rng.uniform(0.8, 2.4, n)))
    d = np.where(cross[:, None], nn, u) * rng.choice([-1, 1], (n, 1))
    speed = np.where(mode == 2, 0.0, rng.uniform(0.6, 1.8, n))
    xy = (r[:, None] * u + lat[:, None] * nn)[:, None] + (speed[:, None] * T_S)[..., None] * d[:, None]
    h = np.where(mode == 2, rng.uniform(-np.pi, np.pi, n), np.arctan2(d[:, 1], d[:, 0]))
    far = np.linalg.norm(xy[:, CURRENT_STEP] - sdc_xy, axis=1) > 70
    pick = np.sort(np.argsort(far, kind="stable")[:keep])
    return xy[pick], np.repeat(h[pick, None], NUM_STEPS, 1)


def _agents(rng, n: int, kind: str, legs, rs: _Routes, ctrl, state) -> tuple:
    """Types [n], local positions [n, 91, 2], headings [n, 91], on-route mask [n, 91]; track
    0 is the SDC. About 80 % vehicles (35 % of them parked, 15 % queued), 12 % pedestrians."""
    fwy = kind == "freeway"
    n_obj = 0 if fwy else min(int(rng.integers(0, 5)), n // 25)
    n_ped = min(0 if fwy else int(rng.binomial(n, 0.12)), n - n_obj - 2)
    n_cyc = min(0 if fwy else int(rng.binomial(n, 0.03)), n - n_obj - 2 - n_ped)
    n_veh, qn = n - n_obj - n_ped - n_cyc, np.zeros(len(ctrl), int)
    r = int(rng.choice(np.flatnonzero(~rs.bike)))   # the SDC: approaching the junction, or first at a red
    red = bool(_red(ctrl, state, rs.lane[r]))
    s0 = rs.s_stop[r] - (3.0 if red else rng.uniform(3, 25))
    sdc_xy = rs.at(np.array(r), np.array(s0))[:2]
    rs.win, slots = rs.near(sdc_xy, 70.0), _Slots(rs)
    sdc = (r, s0, _join_queue(rng, rs, slots, r, ctrl, state, qn)[1] if red else None)
    if not red:
        slots.claim(r, float(s0), force=True)
    queued = _queued(rng, rs, slots, int(round(0.15 * (n_veh - 1))), ctrl, state, qn)
    n_park = 0 if fwy else int(round(0.35 * (n_veh - 1)))
    movers = _movers(rng, rs, slots, n_veh - n_park - len(queued["route"]), fwy, ctrl, state, qn, sdc)
    n_park = n_veh - len(queued["route"]) - len(movers["route"])   # lanes full: the rest is parked
    parts = [movers, queued, _parked(rng, rs, slots, n_park), _cyclists(rng, rs, slots, n_cyc),
             _static(rng, rs, slots, n_obj)]
    xy, h, on = _follow(rng, rs, {k: np.concatenate([q[k] for q in parts]) for k in _KEYS})
    xy_p, h_p = _pedestrians(rng, legs, n_ped, sdc_xy)
    other = np.where(rng.random(n_obj) < 0.2, int(ObjectType.UNSET), int(ObjectType.OTHER))
    types = np.concatenate([np.full(n_veh, VEH), np.full(n_cyc, CYC), other, np.full(n_ped, PED)])
    return (types, np.concatenate([xy, xy_p]), np.concatenate([h, h_p]),
            np.concatenate([on, np.ones((n_ped, NUM_STEPS), bool)]))


def _sizes(rng, types: np.ndarray, fwy: bool) -> np.ndarray:
    """Length, width, height [n, 3] (m) per object type; 7 % of vehicles (freeway 15 %) trucks."""
    n = len(types)
    car = np.stack([np.clip(rng.normal(4.7, 0.35, n), 3.8, 5.6), rng.uniform(1.8, 2.2, n),
                    rng.uniform(1.4, 1.9, n)], 1)
    big = np.stack([rng.uniform(6.5, 12, n), rng.uniform(2.3, 2.6, n), rng.uniform(2.8, 3.8, n)], 1)
    ped = np.stack([rng.uniform(0.5, 1.0, n), rng.uniform(0.5, 1.0, n), rng.uniform(1.5, 1.9, n)], 1)
    cyc = np.stack([rng.normal(1.8, 0.08, n), rng.uniform(0.6, 0.9, n), rng.uniform(1.6, 1.8, n)], 1)
    obj = rng.uniform([0.3, 0.3, 0.5], [1.0, 1.0, 1.2], (n, 3))
    veh = np.where((rng.random(n) < (0.15 if fwy else 0.07))[:, None], big, car)
    t = types[:, None]
    return np.where(t == VEH, veh, np.where(t == PED, ped, np.where(t == CYC, cyc, obj)))


def _validity(rng, seen: np.ndarray) -> np.ndarray:
    """bool [n, 91]: tracked in a random window (30 % of tracks: throughout), minus occlusion
    gaps of 1-3 steps (15 % of tracks), while ``seen`` (on the route, in sensor range)."""
    n, t = len(seen), np.arange(NUM_STEPS)
    span = rng.integers(3, NUM_STEPS + 1, n)
    start = rng.integers(0, NUM_STEPS - span + 1)
    win = (rng.random(n) < 0.3)[:, None] | ((t >= start[:, None]) & (t < (start + span)[:, None]))
    g0, gl = rng.integers(0, NUM_STEPS, (n, 4)), rng.integers(1, 4, (n, 4))
    gaps = (rng.random((n, 4)) < 0.5) & (rng.random((n, 1)) < 0.15)
    return win & ~(gaps[..., None] & (t >= g0[..., None]) & (t < (g0 + gl)[..., None])).any(1) & seen


def _predict(rng, types, valid, seen, xy) -> tuple[np.ndarray, np.ndarray]:
    """1-8 tracks to predict, preferring moving vehicles, the first with ground truth at 3, 5
    and 8 s if any can; their validity is redrawn (long, a few missing future steps), and
    ~10 % of scenarios get one invalid at the current step. Returns indices, difficulties."""
    cand = np.setdiff1d(np.flatnonzero(valid[:, CURRENT_STEP] & np.isin(types, [VEH, PED, CYC])), [0])
    cand = cand if cand.size else np.array([1])
    full = seen[:, [40, 60, 90]].all(1)
    moving = np.linalg.norm(xy[:, CURRENT_STEP] - xy[:, CURRENT_STEP - 1], axis=-1) > 0.1
    wt = (np.where(moving, 4.0, 1.0) * np.where(types == VEH, 1.0, 0.5) * np.where(full, 2.0, 1.0))[cand]
    wf = wt * full[cand]
    first = rng.choice(cand, p=wf / wf.sum()) if wf.any() else cand[0]
    rest, wr = cand[cand != first], wt[cand != first]
    k = min(int(rng.integers(0, 8)), rest.size)
    pred = np.array([first, *(rng.choice(rest, k, replace=False, p=wr / wr.sum()).tolist() if k else [])])
    m, t = len(pred), np.arange(NUM_STEPS)
    end = np.where(rng.random(m) < 0.6, 90, rng.integers(41, 90, m))
    start = np.where(rng.random(m) < 0.8, 0, rng.integers(0, CURRENT_STEP + 1, m))
    miss = (rng.random((m, NUM_STEPS)) < 0.02) & (t > CURRENT_STEP)
    end[0], miss[0] = 90, False
    valid[pred] = seen[pred] & (t >= start[:, None]) & (t <= end[:, None]) & ~miss
    valid[pred, CURRENT_STEP] = True
    if rng.random() < 0.1 and m > 1 and valid[pred[-1]].sum() > 1:
        valid[pred[-1], CURRENT_STEP] = False  # never in WOMD; the pipeline must count it skipped
    return pred, rng.choice([1, 2], m, p=[0.7, 0.3])


def _tracking(rng, types, xy, on) -> tuple:
    """Validity [n, 91] (track 0, the SDC: throughout), the tracks to predict, their
    difficulties and the objects of interest (a set of track indices)."""
    dist = np.linalg.norm(xy - xy[:1], axis=-1)   # from the SDC (m)
    seen = on & (dist < rng.uniform(75, 90))      # WOMD tracks are within ~80 m of the SDC
    valid = _validity(rng, seen)
    valid[0] = True
    pred, difficulty = _predict(rng, types, valid, seen, xy)
    none = ~valid.any(1)
    valid[none, np.argmin(np.where(on[none], dist[none], np.inf), axis=1)] = True
    k = min(int(rng.choice(3, p=[0.25, 0.4, 0.35])), len(pred))
    return valid, pred, difficulty, set(rng.choice(pred, k, replace=False).tolist())


def _perceive(rng, fr: _Frame, types, xy, h) -> tuple:
    """World positions [n, 91, 2] (m), headings [n, 91] (rad) and velocities [n, 91, 2] (m/s)
    as a tracker reports them: a little noise except on still objects, velocities the
    backward differences of the positions (as in WOMD)."""
    still = np.all(np.abs(np.diff(xy, axis=1)) < 1e-9, axis=(1, 2))
    sigma = np.where(types == PED, 0.01, np.where(still, 0.0, 0.003))   # position noise (m)
    xy_w = fr.xy(xy) + rng.normal(0, 1, xy.shape) * sigma[:, None, None]
    hd = fr.heading(h, xy) + rng.normal(0, 1, h.shape) * np.where(types == PED, 0.03, 3 * sigma)[:, None]
    vel = np.diff(xy_w, axis=1, prepend=xy_w[:, :1]) * 10
    vel[:, 0] = vel[:, 1]
    return xy_w, hd, vel


def _order(rng, valid, xy, pred, max_tracks: int | None) -> tuple[np.ndarray, list[int]]:
    """Track ids [n] (increasing with gaps along a random order) and the order to add the
    tracks in: that random order, or WOMD's tf.Example order cut to max_tracks."""
    n = len(xy)
    perm = rng.permutation(n)
    ids = np.empty(n, np.int64)
    ids[perm] = int(rng.integers(0, 3000)) + np.cumsum(rng.integers(1, 12, n))
    if max_tracks is None:
        return ids, perm.tolist()
    now = xy[:, CURRENT_STEP]
    dist = np.where(valid[:, CURRENT_STEP], np.linalg.norm(now - now[0], axis=-1), np.inf)
    head = [*pred.tolist(), 0]
    return ids, (head + [i for i in np.argsort(dist, kind="stable").tolist() if i not in head])[:max_tracks]


# -------------------------------------------------------------------------- API

def scenario_id(seed: int, index: int) -> str:
    """16 lowercase hex characters derived from (seed, index), like WOMD's ids."""
    return hashlib.blake2b(f"wayhome-synth:{seed}:{index}".encode(), digest_size=8).hexdigest()


def generate_scenario(seed: int, index: int = 0, *, num_tracks: int | None = None,
                      max_tracks: int | None = None) -> Scenario:
    """One realistic scenario, deterministic for (seed, index). Built with ScenarioBuilder;
    returns a validated Scenario (world frame; m, rad, m/s).

    num_tracks: the number of tracks (>= 2; default U(80, 250), on freeways U(80, 170)).
    max_tracks (>= 9): keep the tracks to predict, the SDC, then the others nearest the SDC at
    the current step, in that order (WOMD's tf.Example order); otherwise the tracks come in
    random order (the builder puts the tracks to predict first). Either way a track is the
    same for the same (seed, index, num_tracks).
    """
    if num_tracks is not None and num_tracks < 2:
        raise SettingsError(f"num_tracks must be >= 2 (the SDC and a track to predict), got {num_tracks}")
    if max_tracks is not None and max_tracks < 9:
        raise SettingsError(f"max_tracks must be >= 9 (8 tracks to predict and the SDC), got {max_tracks}")
    rng = np.random.default_rng(np.random.SeedSequence([seed, index]))
    b = ScenarioBuilder(scenario_id=scenario_id(seed, index))
    kind, legs, fr, rs, ctrl, state = _map(rng, b)
    n = int(num_tracks) if num_tracks is not None else int(rng.integers(80, 171 if kind == "freeway" else 251))
    types, xy, h, on = _agents(rng, n, kind, legs, rs, ctrl, state)
    valid, pred, difficulty, interest = _tracking(rng, types, xy, on)
    sizes = _sizes(rng, types, kind == "freeway")
    xy_w, hd, vel = _perceive(rng, fr, types, xy, h)
    z = fr.points(xy[:, CURRENT_STEP])[:, 2] + sizes[:, 2] / 2
    ids, order = _order(rng, valid, xy, pred, max_tracks)
    level = dict(zip(pred.tolist(), difficulty.tolist()))
    for i in order:
        b.track(xy_w[i], heading=hd[i], velocity=vel[i], object_type=int(types[i]), size=tuple(sizes[i]),
                valid=valid[i], z=float(z[i]), track_id=int(ids[i]), predict=level.get(i),
                interest=i in interest, sdc=i == 0)
    return b.build()


def write_synthetic(out_dir: str, scenarios: int, files: int = 1, fmt: str = "scenario",
                    seed: int = 0, progress=None) -> list[str]:
    """Write ``scenarios`` scenarios split over ``files`` TFRecord files named like WOMD shards
    (``synthetic.tfrecord-00000-of-00004``); scenario k is ``generate_scenario(seed, k)``
    whatever the split. fmt 'scenario' (Scenario protos) or 'tf_example' (max_tracks=128).
    ``progress(n)`` is called with the number of scenarios written so far after each one.
    Returns the paths (sorted)."""
    if fmt not in ("scenario", "tf_example"):
        raise SettingsError(f"fmt must be 'scenario' or 'tf_example', got {fmt!r}")
    if scenarios < 0 or files < 1:
        raise SettingsError(f"need scenarios >= 0 and files >= 1, got {scenarios} and {files}")
    os.makedirs(out_dir, exist_ok=True)
    encode, cap = (encode_scenario, None) if fmt == "scenario" else (encode_example, EXAMPLE_AGENT_SLOTS)
    done = 0

    def records(lo: int, hi: int):
        nonlocal done
        for k in range(lo, hi):
            yield encode(generate_scenario(seed, k, max_tracks=cap))
            done += 1
            if progress is not None:
                progress(done)

    paths = [os.path.join(out_dir, f"synthetic.tfrecord-{f:05d}-of-{files:05d}") for f in range(files)]
    for f, path in enumerate(paths):
        write_records(path, records(f * scenarios // files, (f + 1) * scenarios // files))
    return sorted(paths)
