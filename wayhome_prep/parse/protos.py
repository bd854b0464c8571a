"""Access to the Waymo protos, with a clear message when they are missing."""

from __future__ import annotations

from functools import cache

from ..errors import MissingDependencyError

INSTALL_HINT = "pip install --no-deps waymo-open-dataset-tf-2-12-0==1.6.7"


@cache
def scenario_pb2():
    """The ``waymo_open_dataset.protos.scenario_pb2`` module."""
    try:
        from waymo_open_dataset.protos import scenario_pb2 as mod  # noqa: PLC0415
    except ImportError as e:
        raise MissingDependencyError(
            f"the Waymo Open Dataset protos are not installed ({e}); install them with "
            f"`{INSTALL_HINT}` (its own pins are stale, hence --no-deps), or run `make install`"
        ) from None
    return mod
