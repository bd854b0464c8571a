"""The synthetic road network: layouts, lanes, lines, edges, crosswalks, signals, routes
(local frame, metres; see the package docstring)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..builder import ScenarioBuilder
from ..womd import CURRENT_STEP, NUM_STEPS, LaneType, MapKind, ObjectType, RoadEdgeType, SignalState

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
