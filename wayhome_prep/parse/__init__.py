"""Bytes of one WOMD record -> a validated ``Scenario``, for either format.

``detect_format`` looks at a record's top-level fields; ``parse_record`` dispatches to the
fast Scenario decoder (``fast``), the reference protobuf path (``reference``) or the
tf.Example decoder (``example``), validates, and turns every failure into a RecordError
that names the file, the record and the problem.
"""

from __future__ import annotations

from typing import Literal

from ..errors import MissingDependencyError, NotWomdError, RecordError, ScenarioError
from ..scenario import Scenario
from .wire import LEN, WireError, fields as wire_fields

Format = Literal["scenario", "tf_example"]
FORMATS: tuple[str, ...] = ("scenario", "tf_example")


def detect_format(data: bytes, path: str = "", record: int = 0) -> Format:
    """'scenario' or 'tf_example', from the record's top-level wire structure."""
    from .example import looks_like_example  # noqa: PLC0415

    try:
        fields = {(fn, wt) for fn, wt, *_ in wire_fields(data, 0, len(data))}
    except (WireError, IndexError):
        fields = None
    if fields is not None:
        if fields == {(1, LEN)} and looks_like_example(data):
            return "tf_example"
        # Scenario: tracks (2) are required in practice, scenario_id (5) always present.
        if (2, LEN) in fields or (5, LEN) in fields:
            return "scenario"
    raise NotWomdError(
        path, record,
        "not a WOMD record: neither a Scenario proto nor a tf.Example with WOMD features",
    )


def parse_record(
    data: bytes, fmt: Format, path: str = "", record: int = -1, fast: bool = True,
    tracks_only: bool = False,
) -> Scenario:
    """Parse and validate one record; RecordError on any problem. ``tracks_only`` skips the
    map and the signals (for statistics over trajectories)."""
    try:
        if fmt == "tf_example":
            from .example import parse_example  # noqa: PLC0415

            scn = parse_example(data, path, record, tracks_only)
        elif fast:
            from .fast import parse_fast  # noqa: PLC0415
            from .protos import scenario_pb2  # noqa: PLC0415

            scenario_pb2()  # the fast path falls back to the protos: require them up front
            scn = parse_fast(data, path, record, tracks_only)
        else:
            from .reference import parse_reference  # noqa: PLC0415

            scn = parse_reference(data, path, record)
        return scn.validate()
    except MissingDependencyError:
        raise
    except ScenarioError as e:
        raise RecordError(path, record, str(e)) from None
    except RecordError:
        raise
    except Exception as e:  # protobuf DecodeError, WireError, ... from deep inside
        raise RecordError(path, record, f"cannot decode as a WOMD {fmt} record ({type(e).__name__}: {e})") from None
