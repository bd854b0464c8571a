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

import numpy as np

from ..builder import ScenarioBuilder
from ..errors import SettingsError
from ..io.encode import encode_example, encode_scenario
from ..io.tfrecord import write_records
from ..scenario import Scenario
from ..womd import CURRENT_STEP, EXAMPLE_AGENT_SLOTS
from .agents import _agents, _order, _perceive, _sizes, _tracking
from .roads import _map

__all__ = ["generate_scenario", "scenario_id", "write_synthetic"]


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
