"""Build settings: frozen, validated dataclasses, passed whole and stored with the data.

``BuildSpec`` holds everything that decides the bytes of a sample; it round-trips through
``to_dict`` / ``from_dict`` (JSON in the store, TOML for the ``pipelines/`` presets), so a
trainer can rebuild the grid of every sample from the store alone. Invalid settings raise
``SettingsError`` naming the setting and the value.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from .errors import SettingsError
from .womd import CURRENT_STEP, NUM_FUTURE, STEP_HZ

SCALING_MODES = ("static", "time", "velocity")
TARGET_KINDS = ("gaussian", "onehot")
PAPER_TIME_TABLE = ((3.0, 3.0), (5.0, 2.0), (8.0, 1.0))  # horizon s -> px/m (WayHome)
MAX_AGENTS = 128


def _fail(setting: str, value: Any, why: str) -> None:
    raise SettingsError(f"{setting} = {value!r}: {why}")


def _number(setting: str, value: Any, *, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        _fail(setting, value, "expected a finite number")
    if positive and value <= 0:
        _fail(setting, value, "must be > 0")
    return float(value)


@dataclass(frozen=True)
class GridSpec:
    """The H x W grid and its anchor pixel (r0, c0), whose centre is the target's current
    position. Defaults: 256 x 256, r0 = H/2, c0 = W/4 (the agent looks right)."""

    height: int = 256
    width: int = 256
    anchor_row: float | None = None
    anchor_col: float | None = None

    def __post_init__(self):
        for name in ("height", "width"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 8 <= v <= 4096:
                _fail(f"grid.{name}", v, "expected an integer in 8..4096")
        if self.anchor_row is None:
            object.__setattr__(self, "anchor_row", self.height / 2)
        if self.anchor_col is None:
            object.__setattr__(self, "anchor_col", self.width / 4)
        for name, size in (("anchor_row", self.height), ("anchor_col", self.width)):
            v = _number(f"grid.{name}", getattr(self, name), positive=False)
            if not -0.5 <= v < size - 0.5:
                _fail(f"grid.{name}", v, f"the anchor must lie inside the grid (-0.5 <= value < {size - 0.5})")
            object.__setattr__(self, name, v)

    @property
    def anchor(self) -> tuple[float, float]:
        return (self.anchor_row, self.anchor_col)


@dataclass(frozen=True)
class ScalingSpec:
    """How many pixels per metre each horizon's grid uses.

    static: ``ppm`` for every horizon. time: ``time_table`` (horizon s, px/m) pairs; a
    horizon missing from it is an error. velocity: ``base_ppm / gamma(v)``, gamma being
    Waymo's speed scale of the target's current speed (so px/m in [1, 2] x base_ppm).
    """

    mode: str = "velocity"
    ppm: float = 1.0
    time_table: tuple[tuple[float, float], ...] = PAPER_TIME_TABLE
    base_ppm: float = 1.0

    def __post_init__(self):
        if self.mode not in SCALING_MODES:
            _fail("scaling.mode", self.mode, f"expected one of {', '.join(SCALING_MODES)}")
        object.__setattr__(self, "ppm", _number("scaling.ppm", self.ppm))
        object.__setattr__(self, "base_ppm", _number("scaling.base_ppm", self.base_ppm))
        table = []
        try:
            items = list(self.time_table)
            for h, p in items:
                table.append((_horizon("scaling.time_table horizon", h),
                              _number(f"scaling.time_table[{h}]", p)))
        except (TypeError, ValueError) as e:
            if isinstance(e, SettingsError):
                raise
            _fail("scaling.time_table", self.time_table, "expected (horizon_s, px_per_m) pairs")
        if len({h for h, _ in table}) != len(table):
            _fail("scaling.time_table", self.time_table, "a horizon appears twice")
        object.__setattr__(self, "time_table", tuple(sorted(table)))

    def time_ppm(self, horizon_s: float) -> float:
        for h, p in self.time_table:
            if abs(h - horizon_s) < 1e-6:
                return p
        have = ", ".join(f"{h:g}" for h, _ in self.time_table)
        raise SettingsError(
            f"scaling.time_table has no entry for horizon {horizon_s:g} s (it has {have}); "
            "give one per horizon, e.g. from `wayhome-prep coverage-report`"
        )


@dataclass(frozen=True)
class TargetSpec:
    """Heatmap targets: a peak-normalised gaussian (sigma in pixels) or a one-hot pixel."""

    kind: str = "gaussian"
    sigma_px: float = 2.0

    def __post_init__(self):
        if self.kind not in TARGET_KINDS:
            _fail("target.kind", self.kind, f"expected one of {', '.join(TARGET_KINDS)}")
        s = _number("target.sigma_px", self.sigma_px)
        if s > 64:
            _fail("target.sigma_px", s, "must be <= 64 pixels")
        object.__setattr__(self, "sigma_px", s)


@dataclass(frozen=True)
class SelectSpec:
    """Which tracks become samples: the tracks to predict (valid at the current step) and,
    with ``all_agents``, also every other vehicle, pedestrian and cyclist valid then."""

    all_agents: bool = False

    def __post_init__(self):
        if not isinstance(self.all_agents, bool):
            _fail("select.all_agents", self.all_agents, "expected true or false")


@dataclass(frozen=True)
class RasterSpec:
    """Drawing options of the top view (uint8 0 / 255; anti-aliased edges optional)."""

    antialias: bool = False

    def __post_init__(self):
        if not isinstance(self.antialias, bool):
            _fail("raster.antialias", self.antialias, "expected true or false")


def _horizon(setting: str, h: Any) -> float:
    v = _number(setting, h)
    steps = round(v * STEP_HZ)
    if abs(v * STEP_HZ - steps) > 1e-6 or not 1 <= steps <= NUM_FUTURE:
        _fail(setting, h, f"a horizon must be a multiple of 0.1 s in 0.1..{NUM_FUTURE / STEP_HZ:g}")
    return steps / STEP_HZ


def parse_horizons(value: Any) -> tuple[float, ...]:
    """'3,5,8' | 'all' | [3, 5, 8] -> sorted unique horizons in seconds."""
    if isinstance(value, str):
        if value.strip().lower() == "all":
            return tuple(k / STEP_HZ for k in range(1, NUM_FUTURE + 1))
        try:
            value = [float(x) for x in value.split(",") if x.strip()]
        except ValueError:
            _fail("horizons", value, "expected 'all' or comma-separated seconds like '3,5,8'")
    try:
        hs = [_horizon("horizons", h) for h in value]
    except TypeError:
        _fail("horizons", value, "expected a list of seconds")
    if not hs:
        _fail("horizons", value, "at least one horizon is needed")
    return tuple(sorted(set(hs)))


@dataclass(frozen=True)
class BuildSpec:
    """Every setting that decides a sample's bytes."""

    grid: GridSpec = field(default_factory=GridSpec)
    scaling: ScalingSpec = field(default_factory=ScalingSpec)
    horizons: tuple[float, ...] = (3.0, 5.0, 8.0)
    target: TargetSpec = field(default_factory=TargetSpec)
    select: SelectSpec = field(default_factory=SelectSpec)
    raster: RasterSpec = field(default_factory=RasterSpec)

    def __post_init__(self):
        for name, cls in (("grid", GridSpec), ("scaling", ScalingSpec), ("target", TargetSpec),
                          ("select", SelectSpec), ("raster", RasterSpec)):
            if not isinstance(getattr(self, name), cls):
                _fail(name, getattr(self, name), f"expected a {cls.__name__}")
        object.__setattr__(self, "horizons", parse_horizons(list(self.horizons)))
        if self.scaling.mode == "time":
            for h in self.horizons:
                self.scaling.time_ppm(h)  # raises for a horizon missing from the table

    # -------------------------------------------------------------- derived
    @property
    def horizon_steps(self) -> tuple[int, ...]:
        """Track step of each horizon: 10 + 10 * h."""
        return tuple(CURRENT_STEP + round(h * STEP_HZ) for h in self.horizons)

    @property
    def num_topviews(self) -> int:
        return len(self.topview_ppm_static()) if self.scaling.mode == "time" else 1

    def topview_ppm_static(self) -> tuple[float, ...]:
        """For time scaling: the distinct px/m values, in order of first horizon."""
        out: list[float] = []
        for h in self.horizons:
            p = self.scaling.time_ppm(h)
            if p not in out:
                out.append(p)
        return tuple(out)

    @property
    def horizon_topview(self) -> tuple[int, ...]:
        """Index of the top view each horizon's heatmap is drawn at."""
        if self.scaling.mode != "time":
            return (0,) * len(self.horizons)
        ppms = self.topview_ppm_static()
        return tuple(ppms.index(self.scaling.time_ppm(h)) for h in self.horizons)

    # --------------------------------------------------------- serialisation
    def to_dict(self) -> dict:
        d = asdict(self)
        d["horizons"] = list(self.horizons)
        d["scaling"]["time_table"] = [list(x) for x in self.scaling.time_table]
        return d

    @staticmethod
    def from_dict(d: dict) -> "BuildSpec":
        if not isinstance(d, dict):
            _fail("spec", d, "expected a table")
        parts = {"grid": GridSpec, "scaling": ScalingSpec, "target": TargetSpec,
                 "select": SelectSpec, "raster": RasterSpec}
        unknown = set(d) - set(parts) - {"horizons"}
        if unknown:
            _fail("spec", sorted(unknown)[0], f"unknown setting; expected {', '.join(sorted(parts) + ['horizons'])}")
        kw: dict[str, Any] = {}
        for name, cls in parts.items():
            if name in d:
                sub = d[name]
                if not isinstance(sub, dict):
                    _fail(name, sub, "expected a table")
                names = {f.name for f in fields(cls)}
                bad = set(sub) - names
                if bad:
                    _fail(f"{name}.{sorted(bad)[0]}", sub[sorted(bad)[0]],
                          f"unknown setting; expected one of {', '.join(sorted(names))}")
                if name == "scaling" and "time_table" in sub:
                    sub = dict(sub, time_table=_table(sub["time_table"]))
                kw[name] = cls(**sub)
        if "horizons" in d:
            kw["horizons"] = parse_horizons(d["horizons"])
        return BuildSpec(**kw)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    def with_(self, **changes) -> "BuildSpec":
        return replace(self, **changes)


def _table(value: Any) -> tuple[tuple[float, float], ...]:
    """A time table from [[h, ppm], ...] or {"3": 3, ...}."""
    if isinstance(value, dict):
        try:
            return tuple((float(k), v) for k, v in value.items())
        except ValueError:
            _fail("scaling.time_table", value, "keys must be horizons in seconds")
    try:
        return tuple((h, p) for h, p in value)
    except (TypeError, ValueError):
        _fail("scaling.time_table", value, "expected (horizon_s, px_per_m) pairs")


def load_time_table(value: str) -> tuple[tuple[float, float], ...]:
    """'3:3,5:2,8:1' or the path of a coverage-report JSON (its recommended table)."""
    path = Path(value)
    if path.suffix.lower() == ".json" or path.is_file():
        try:
            doc = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise SettingsError(f"--time-scales {value}: cannot read a coverage report ({e})") from None
        table = (doc.get("recommended") or {}).get("time_table")
        if not table:
            raise SettingsError(f"--time-scales {value}: no recommended time_table in it "
                                "(is it a `wayhome-prep coverage-report` coverage.json?)")
        # horizons without a recommendation (no data, or no candidate met the threshold) are
        # left out: a build that needs one fails naming the horizon
        usable = [(h, p) for h, p in table if p is not None]
        if not usable:
            raise SettingsError(f"--time-scales {value}: no candidate px/m met the threshold at any "
                                "horizon; add smaller candidates to the report")
        return _table(usable)
    pairs = []
    for item in value.split(","):
        try:
            h, p = item.split(":")
            pairs.append((float(h), float(p)))
        except ValueError:
            raise SettingsError(f"--time-scales {value!r}: expected H:PPM pairs like 3:3,5:2,8:1 "
                                "or a coverage-report JSON") from None
    return tuple(pairs)


def spec_diff(a: dict, b: dict, prefix: str = "") -> list[str]:
    """Human-readable differences between two spec dicts (for resume mismatches)."""
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k, "<absent>"), b.get(k, "<absent>")
        if isinstance(va, dict) and isinstance(vb, dict):
            out += spec_diff(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k}: {va!r} (store) vs {vb!r} (now)")
    return out


PRESET_DIR = Path(__file__).resolve().parent.parent / "pipelines"


def preset_names() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.toml")) if PRESET_DIR.is_dir() else []


def load_spec(name_or_path: str | None) -> BuildSpec:
    """A preset name (``pipelines/<name>.toml``) or a TOML file -> BuildSpec."""
    if name_or_path is None:
        return BuildSpec()
    path = Path(name_or_path)
    if not path.suffix and not path.exists():
        path = PRESET_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        names = ", ".join(preset_names()) or "none found"
        raise SettingsError(f"config {name_or_path!r}: no such preset or TOML file (presets: {names})")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise SettingsError(f"config {path}: not valid TOML ({e})") from None
    data.pop("description", None)
    return BuildSpec.from_dict(data)
