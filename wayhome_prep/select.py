"""Which tracks become samples, and why the others do not (every track to predict is
accounted for: selected, or skipped with a counted reason)."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from .scenario import Scenario
from .specs import SelectSpec
from .womd import CURRENT_STEP, ObjectType

# Skip reasons (keys of the summaries in the store and the CLI).
INVALID_AT_CURRENT = "invalid_at_current"
PREDICTABLE_TYPES = (ObjectType.VEHICLE, ObjectType.PEDESTRIAN, ObjectType.CYCLIST)


@dataclass(frozen=True, eq=False)
class Selection:
    """track_indices int32 [K] in scenario order; difficulty int8 [K] (0 for extra agents);
    is_predict bool [K]; skipped: reason -> number of tracks to predict skipped."""

    track_indices: np.ndarray
    difficulty: np.ndarray
    is_predict: np.ndarray
    skipped: Counter = field(default_factory=Counter)


def select_targets(scn: Scenario, spec: SelectSpec) -> Selection:
    """Tracks to predict that are valid at the current step (and, with ``all_agents``, every
    other vehicle / pedestrian / cyclist valid then), in track order."""
    valid_now = scn.valid[:, CURRENT_STEP]
    pred = scn.predict_indices.astype(np.int64)
    ok = valid_now[pred]
    skipped = Counter({INVALID_AT_CURRENT: int((~ok).sum())} if (~ok).any() else {})
    difficulty = np.zeros(scn.num_tracks, np.int8)
    difficulty[pred] = scn.predict_difficulty
    chosen = np.zeros(scn.num_tracks, bool)
    chosen[pred[ok]] = True
    is_predict = chosen.copy()
    if spec.all_agents:
        chosen |= valid_now & np.isin(scn.object_types, PREDICTABLE_TYPES)
    idx = np.flatnonzero(chosen).astype(np.int32)
    return Selection(idx, difficulty[idx], is_predict[idx], skipped)
