"""Synthetic agents on the road network: vehicles on routes, queues, parked cars, cyclists,
pedestrians, their validity, tracks to predict and perception noise."""

from __future__ import annotations

import numpy as np

from ..womd import CURRENT_STEP, NUM_STEPS, ObjectType
from .roads import (
    CYC,
    GO,
    PED,
    TAU,
    VEH,
    T_S,
    _Frame,
    _Leg,
    _Routes,
)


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
