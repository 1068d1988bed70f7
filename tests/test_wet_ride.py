"""Test rides with water spraying: wetness levels, per-rail spraying, event grouping, the
wet_intervals programme's laws (article Section 4, Figs. 14 and 15) on a small grid."""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pandas as pd
import pytest

from tests.conftest import run_cli
from torsim.analysis.events import (
    EventSelection,
    group_report,
    mu_column,
    nearest_mode,
    torsional_events,
)
from torsim.campaigns.spec import expand_cases, load_campaign
from torsim.config.parameters import DATA_DIR
from torsim.config.scenario import Spraying, load_scenario, wetness_factor
from torsim.errors import TorsimInputError
from torsim.run.simulation import Simulation


def test_wetness_interpolates_polach_mu0_between_dry_and_wet():
    sets = tomllib.loads((DATA_DIR / "conditions.toml").read_text())
    ratio = sets["wet"]["mu0"] / sets["dry"]["mu0"]  # 0.30 / 0.55, Polach 2005
    assert wetness_factor(0.0) == 1.0
    assert wetness_factor(1.0) == pytest.approx(ratio, rel=1e-12)
    assert wetness_factor(0.5) == pytest.approx(0.5 * (1.0 + ratio), rel=1e-12)
    with pytest.raises(ValueError, match="0 … 1"):
        wetness_factor(1.2)


def test_spraying_per_rail_positions_and_seeded_scatter():
    spray = Spraying(
        start_time=0.5,
        wet_length=10.0,
        dry_length=5.0,
        count=3,
        wetness={"left": 0.8, "right": 0.4},
        scatter=0.2,
        seed=7,
    )
    speed = 10.0  # m/s
    secs = spray.sections(speed)
    left = [s for s in secs if s.wheel == "left"]
    right = [s for s in secs if s.wheel == "right"]
    assert [(s.start, s.end) for s in left] == [(5.0, 15.0), (20.0, 30.0), (35.0, 45.0)]
    assert [(s.start, s.end) for s in right] == [(s.start, s.end) for s in left]
    levels = spray.wetness_levels()
    for rail, mean in (("left", 0.8), ("right", 0.4)):
        assert all(mean * 0.8 - 1e-12 <= w <= mean * 1.2 + 1e-12 for w in levels[rail])
        assert len(set(levels[rail])) == 3  # scattered from interval to interval
    # the same seed replays exactly, another seed does not
    assert Spraying(**{**spray.model_dump(), "seed": 7}).wetness_levels() == levels
    assert Spraying(**{**spray.model_dump(), "seed": 8}).wetness_levels() != levels
    # the rails are wetted unequally, each level mapped through C1
    for s, w in zip(left, levels["left"], strict=True):
        assert s.mu_factor == pytest.approx(wetness_factor(w))
    assert spray.end(speed) == pytest.approx(5.0 + 3 * 15.0)
    # a rail at wetness 0 gets no section; without scatter every interval is alike
    dry_right = Spraying(wet_length=1.0, dry_length=1.0, wetness={"left": 0.5, "right": 0.0})
    assert {s.wheel for s in dry_right.sections(5.0)} == {"left"}


def test_start_time_needs_a_held_speed():
    with pytest.raises(TorsimInputError, match="start_time needs a held speed"):
        load_scenario("wet_ride", [("hold_speed", False), ("duration", 5.0)])


def test_nearest_mode_uses_the_article_numbering():
    freqs = [0.0, 21.28, 50.76, 181.77]
    assert nearest_mode(50.2, freqs) == 3
    assert nearest_mode(22.9, freqs) == 2
    assert nearest_mode(float("nan"), freqs) is None


def test_group_report_fits_only_the_qualifying_events():
    # a known law |dμ| = 0.8 s/m · dv_s + 0.005 for events at the limit; two outliers that
    # arrive on a swinging axle or below the limit must not enter the fit
    dv = np.array([0.05, 0.10, 0.15, 0.20])
    rows = [
        {
            "speed_kmh": 20.0,
            "change": "dry->wet",
            "rails": "one",
            "wheel": "left",
            "d_vs": x,
            "d_mu": -(0.8 * x + 0.005),
            "dt_max": 0.019,
            "mt_first_max": 1e4,
            "frequency_hz": 50.8,
            "mode": 3,
            "mt_abs_max": 2e4 + 1e5 * x,
            "amplitude_before_nm": 0.0,
            "utilisation": 0.99,
            "working_point": 0.7,
        }
        for x in dv
    ]
    outliers = [
        {**rows[0], "d_vs": -0.8, "amplitude_before_nm": 5e4, "mt_abs_max": 9e4},
        {**rows[0], "d_vs": 0.5, "utilisation": 0.9},
        {**rows[0], "d_vs": 0.6, "working_point": 3.0},
    ]
    groups = group_report(pd.DataFrame(rows + outliers))
    assert len(groups) == 1
    g = groups[0]
    assert (g["n_events"], g["n_fit"], g["superposed"]) == (7, 4, 1)
    assert g["d_mu_over_d_vs"]["slope"] == pytest.approx(0.8, rel=1e-9)
    assert g["d_mu_over_d_vs"]["intercept"] == pytest.approx(0.005, abs=1e-12)
    assert g["d_mu_over_d_vs"]["r2"] == pytest.approx(1.0)
    assert g["peak_torque_nm"] == 9e4  # over all events, the superposed one included
    assert g["mode"] == 3
    # unknown state (NaN, e.g. a measured ride) does not exclude an event
    unknown = pd.DataFrame([{**rows[0], "utilisation": math.nan, "working_point": math.nan}])
    assert EventSelection().mask(unknown).tolist() == [True]


def test_one_definition_of_dmu_for_every_group():
    simulated = pd.DataFrame({"d_mu": [-0.1, -0.2], "d_mu_transmitted": [-0.08, -0.15]})
    with_measured = pd.DataFrame({"d_mu": [-0.1, math.nan], "d_mu_transmitted": [-0.08, -0.15]})
    assert mu_column(simulated) == "d_mu"
    assert mu_column(with_measured) == "d_mu_transmitted"
    assert mu_column(with_measured, "available") == "d_mu"
    with pytest.raises(ValueError, match="auto, available or transmitted"):
        mu_column(simulated, "rail")


@pytest.fixture(scope="module")
def wet_and_both(br120):
    """A short ride at 20 km/h: the left rail alone, and both rails unequally."""
    out = {}
    for label, wetness in (("left", {"left": 0.6}), ("both", {"left": 0.6, "right": 0.3})):
        sc = load_scenario(
            "wet_ride",
            [
                ("spraying.count", 1),
                ("spraying.wet_length", 8.0),
                ("spraying.dry_length", 4.0),
                ("spraying.wetness", wetness),
            ],
        )
        out[label] = torsional_events(Simulation(br120, sc).run())
    return out


def test_events_carry_change_rails_mode_and_state(wet_and_both):
    left = wet_and_both["left"]
    assert [(e.wheel, e.change, e.rails) for e in left] == [
        ("left", "dry->wet", "one"),
        ("left", "wet->dry", "one"),
    ]
    drop = left[0]
    assert drop.time_s == pytest.approx(0.25, abs=2e-4)  # start_time: where V·0.25 s is
    # the scenario starts at 97 % of the maximum and the slip control raises the torque:
    # the water arrives at the adhesion limit, left of the maximum, on an axle at rest
    assert 0.97 <= drop.utilisation <= 1.0 and drop.working_point < 1.0
    assert drop.amplitude_before_nm < 100.0
    assert drop.mode == 3 and abs(drop.frequency_hz - 50.76) < 3
    # the transmitted μ drops less than the rail's available μ: by the slip's turning point the
    # wheel has slipped further up the new, lower characteristic (left of its maximum)
    assert drop.d_mu < drop.d_mu_transmitted < 0
    # the drop's swing is still present when the rail dries 8 m later
    assert left[1].amplitude_before_nm > drop.amplitude_before_nm
    both = wet_and_both["both"]
    assert {(e.wheel, e.rails) for e in both if e.change == "dry->wet"} == {
        ("right", "both"),
        ("left", "both"),
    }


def test_builtin_programme_is_the_test_ride():
    spec = load_campaign("wet_intervals")
    cases = expand_cases(spec)
    assert len(cases) == 32
    speeds = {c.scenario["initial_speed_kmh"] for c in cases}
    assert speeds == {10.0, 20.0, 40.0, 60.0}
    left_only = [c for c in cases if set(c.scenario["spraying"]["wetness"]) == {"left"}]
    levels = sorted({c.scenario["spraying"]["wetness"]["left"] for c in left_only})
    assert levels[-1] / levels[0] >= 3  # |dμ| spans at least 3:1 (linear in the wetness)
    for c in cases:
        wet = c.scenario["spraying"]["wetness"]
        assert wet.get("right", 0.0) != wet["left"]  # two rails are never wetted alike


def test_small_programme_reproduces_the_measured_laws_and_replays(tmp_path):
    """Per speed level, drops on the indirectly driven wheel's rail: |dμ| linear in dv_s with
    a positive slope, the wheelset mode, a characteristic dt_max; a --fresh rerun stores the
    same events (seeded scatter)."""
    spec = tmp_path / "mini.toml"
    spec.write_text(
        """
name = "mini_ride"
scenario = "wet_ride"
[set]
"scenario.spraying.count" = 1
"scenario.spraying.wet_length" = 8.0
"scenario.spraying.dry_length" = 4.0
"scenario.spraying.scatter" = 0.1
"scenario.spraying.seed" = 5
[grid]
"scenario.initial_speed_kmh" = [20.0, 60.0]
"scenario.spraying.wetness" = [{ left = 0.3 }, { left = 0.6 }, { left = 0.95 }]
"""
    )
    db = tmp_path / "m.db"
    assert run_cli("campaign", "run", str(spec), "--db", str(db), "--workers", "2").returncode == 0
    report = json.loads(
        run_cli("campaign", "report", "mini_ride", "--db", str(db), "--json").stdout
    )
    laws = [
        g
        for g in report["groups"]
        if (g["change"], g["rails"], g["wheel"]) == ("dry->wet", "one", "left")
    ]
    assert sorted(g["speed_kmh"] for g in laws) == [20.0, 60.0]
    for g in laws:
        fit = g["d_mu_over_d_vs"]
        assert g["n_fit"] == 3 and fit["slope"] > 0 and fit["r2"] >= 0.9
        low, high = g["d_mu_abs_range"]
        assert high >= 2.5 * low
        assert abs(g["frequency_hz_median"] - 50.8) <= 3 and g["mode"] == 3
        assert g["dt_max_std_s"] / g["dt_max_mean_s"] <= 0.10
    query = (
        "select e.* from events e join runs r on r.id = e.run_id order by r.param_hash, e.time_s"
    )
    first = run_cli("db", "query", query, "--db", str(db), "--format", "json").stdout
    seeds = run_cli(
        "db", "query", "select distinct seed from runs", "--db", str(db), "--format", "json"
    )
    assert json.loads(seeds.stdout) == [{"seed": 5}]
    fresh = run_cli("campaign", "run", str(spec), "--db", str(db), "--workers", "2", "--fresh")
    assert fresh.returncode == 0
    again = run_cli("db", "query", query, "--db", str(db), "--format", "json").stdout
    strip = [{k: v for k, v in e.items() if k not in ("id", "run_id")} for e in json.loads(first)]
    assert strip == [
        {k: v for k, v in e.items() if k not in ("id", "run_id")} for e in json.loads(again)
    ]
    # a second campaign beside it: one report, grouped by campaign, one overlaid figure each
    other = tmp_path / "other.toml"
    other.write_text(
        spec.read_text().replace('"mini_ride"', '"other_ride"').replace("[20.0, 60.0]", "[40.0]")
    )
    assert run_cli("campaign", "run", str(other), "--db", str(db)).returncode == 0
    both = run_cli("campaign", "report", "mini_ride", "other_ride", "--db", str(db), "--json")
    groups = json.loads(both.stdout)["groups"]
    assert {(g["campaign"], g["speed_kmh"]) for g in groups} == {
        ("mini_ride", 20.0),
        ("mini_ride", 60.0),
        ("other_ride", 40.0),
    }
    figs = tmp_path / "figs"
    plot = run_cli(
        "campaign", "plot", "mini_ride", "other_ride", "--db", str(db), "--out", str(figs)
    )
    assert plot.returncode == 0, plot.stderr
    assert (figs / "mini_ride_vs_other_ride_fig14_dmu_over_dvs.png").stat().st_size > 10_000
    missing = run_cli("campaign", "report", "mini_ride", "nosuch", "--db", str(db))
    assert missing.returncode == 2 and "nosuch" in missing.stderr
