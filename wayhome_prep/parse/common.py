"""Checks shared by the parsers of both formats."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import ScenarioError
from ..womd import CURRENT_STEP, NUM_STEPS


def check_steps(counts: Sequence[int], track_ids: np.ndarray) -> None:
    """Every track must have exactly 91 states."""
    bad = [i for i, c in enumerate(counts) if c != NUM_STEPS]
    if bad:
        i = bad[0]
        more = f" (and {len(bad) - 1} more tracks)" if len(bad) > 1 else ""
        raise ScenarioError(
            f"track {i} (id {int(track_ids[i])}) has {counts[i]} states, "
            f"WOMD scenarios have {NUM_STEPS}{more}"
        )


def check_current_index(value: int) -> None:
    if value != CURRENT_STEP:
        raise ScenarioError(
            f"current_time_index is {value}, expected {CURRENT_STEP} (WOMD motion scenarios)"
        )
