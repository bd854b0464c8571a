"""Build settings: validation messages name the setting and the value; presets and round trips."""

from __future__ import annotations

import json

import pytest

from wayhome_prep.errors import SettingsError
from wayhome_prep.specs import (
    BuildSpec,
    GridSpec,
    ScalingSpec,
    TargetSpec,
    load_spec,
    load_time_table,
    parse_horizons,
    preset_names,
)


def test_defaults_follow_the_contract():
    s = BuildSpec()
    assert (s.grid.height, s.grid.width, s.grid.anchor) == (256, 256, (128.0, 64.0))
    assert s.scaling.mode == "velocity" and s.horizons == (3.0, 5.0, 8.0)
    assert s.horizon_steps == (40, 60, 90) and s.num_topviews == 1 and s.horizon_topview == (0, 0, 0)


def test_presets_load_and_round_trip():
    assert {"velocity", "time", "static"} <= set(preset_names())
    for name in preset_names():
        s = load_spec(name)
        assert BuildSpec.from_dict(json.loads(s.to_json())) == s
    t = load_spec("time")
    assert t.topview_ppm_static() == (3.0, 2.0, 1.0) and t.horizon_topview == (0, 1, 2)


def test_time_table_shares_top_views():
    s = BuildSpec(scaling=ScalingSpec("time", time_table=((3, 2.0), (5, 2.0), (8, 1.0))))
    assert s.num_topviews == 2 and s.horizon_topview == (0, 0, 1)


def test_horizons():
    assert parse_horizons("8,3,5,3") == (3.0, 5.0, 8.0)
    assert len(parse_horizons("all")) == 80 and parse_horizons("all")[0] == 0.1
    with pytest.raises(SettingsError, match=r"horizons = 8\.05: a horizon must be a multiple of 0\.1 s"):
        parse_horizons([8.05])
    with pytest.raises(SettingsError, match="horizons = 9"):
        parse_horizons([9])
    with pytest.raises(SettingsError, match="at least one horizon"):
        parse_horizons([])


@pytest.mark.parametrize("make, message", [
    (lambda: GridSpec(height=0), r"grid\.height = 0: expected an integer in 8\.\.4096"),
    (lambda: GridSpec(anchor_row=300), r"grid\.anchor_row = 300\.0: the anchor must lie inside the grid"),
    (lambda: ScalingSpec(mode="log"), r"scaling\.mode = 'log': expected one of static, time, velocity"),
    (lambda: ScalingSpec(ppm=-1), r"scaling\.ppm = -1: must be > 0"),
    (lambda: ScalingSpec(base_ppm=float("nan")), r"scaling\.base_ppm = nan: expected a finite number"),
    (lambda: ScalingSpec(time_table=((3, 1), (3, 2))), r"scaling\.time_table = .*a horizon appears twice"),
    (lambda: TargetSpec(kind="box"), r"target\.kind = 'box': expected one of gaussian, onehot"),
    (lambda: TargetSpec(sigma_px=0), r"target\.sigma_px = 0: must be > 0"),
    (lambda: BuildSpec(scaling=ScalingSpec("time"), horizons=(3, 4)),
     r"scaling\.time_table has no entry for horizon 4 s \(it has 3, 5, 8\)"),
    (lambda: BuildSpec.from_dict({"grid": {"size": 3}}), r"grid\.size = 3: unknown setting"),
    (lambda: BuildSpec.from_dict({"colour": 1}), r"spec = 'colour': unknown setting"),
    (lambda: load_spec("nonexistent-preset"), r"config 'nonexistent-preset': no such preset"),
])
def test_settings_errors(make, message):
    with pytest.raises(SettingsError, match=message):
        make()


def test_time_table_sources(tmp_path):
    assert load_time_table("3:3,5:2,8:1") == ((3.0, 3.0), (5.0, 2.0), (8.0, 1.0))
    with pytest.raises(SettingsError, match="expected H:PPM pairs"):
        load_time_table("3=3")
    report = tmp_path / "coverage.json"
    report.write_text(json.dumps({"recommended": {"time_table": [[3, 4], [5, 2]]}}))
    assert load_time_table(str(report)) == ((3.0, 4.0), (5.0, 2.0))
    report.write_text(json.dumps({"recommended": {"time_table": [[3, None], [5, 2.0]]}}))
    assert load_time_table(str(report)) == ((5.0, 2.0),)
    with pytest.raises(SettingsError, match=r"scaling\.time_table has no entry for horizon 3 s"):
        BuildSpec(scaling=ScalingSpec("time", time_table=load_time_table(str(report))))
    report.write_text(json.dumps({"recommended": {"time_table": [[3, None]]}}))
    with pytest.raises(SettingsError, match="no candidate px/m met the threshold at any horizon"):
        load_time_table(str(report))
    (tmp_path / "bad.toml").write_text("grid = [")
    with pytest.raises(SettingsError, match="not valid TOML"):
        load_spec(str(tmp_path / "bad.toml"))
