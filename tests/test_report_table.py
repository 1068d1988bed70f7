"""``torsim campaign report`` as a newcomer reads it: the slope under |dμ|/|dv_s| is a
magnitude, a fit through two events has no R² (it is 1 whatever the events), a fit over fewer
than 4 events or with R² < 0.9 is "no law (n, R²)", not a slope, and a missing value has one
mark."""

from __future__ import annotations

import re

from tests.inprocess import invoke
from torsim.analysis.events import linear_fit
from torsim.campaigns.runner import run_campaign
from torsim.campaigns.spec import CampaignSpec
from torsim.cli.campaign_cmd import MISSING, _law, _number
from torsim.db.store import Store


def test_missing_mark_for_none_and_nan():
    assert _number(None, ".3f") == _number(float("nan"), ".1f") == MISSING
    assert _number(0.5, ".3f") == "0.500"


def test_report_of_a_two_event_fit(tmp_path):
    db = str(tmp_path / "t.db")
    spec = CampaignSpec.model_validate(
        {
            "name": "two_drops",
            "scenario": "adhesion_step",
            "set": {"scenario.duration": 0.35},
            "grid": {"scenario.adhesion_drop": [0.3, 0.6]},
        }
    )
    assert run_campaign(spec, Store(db), workers=1).done == 2
    result = invoke("campaign", "report", "two_drops", "--db", db)
    assert result.exit_code == 0, result.stderr
    out = result.stdout
    assert "|dμ|/|dv_s|" in out and "nan" not in out.lower()
    row = next(line for line in out.splitlines() if "dry->wet" in line)
    cells = [c.strip() for c in re.split(r"[│|]", row) if c.strip()]
    fit_all, slope, r2 = cells[4], cells[5], cells[6]
    assert fit_all == "2/2" and r2 == MISSING  # two points: no R²
    assert slope == f"no law (2, {MISSING})"  # two events make no law
    assert "--mu auto switched" not in out  # simulations only: the rail's μ


def test_a_law_needs_four_events_and_r2_of_0_9():
    """The slope of a fit is printed only for a law: 4 events or more and R² ≥ 0.9; else
    "no law (n, R²)" — e.g. the scattered wet→dry rows of a locomotive's report."""
    line = linear_fit([-0.1, -0.2, -0.3, -0.4], [0.08, 0.16, 0.24, 0.32])  # |dμ| = 0.8 |dv_s|
    assert _law(line) == "0.800"
    assert _law(linear_fit([-0.1, -0.2, -0.3], [0.08, 0.16, 0.24])) == "no law (3, 1.00)"
    scattered = linear_fit([-0.1, -0.2, -0.3, -0.4, -0.5], [0.3, 0.1, 0.35, 0.05, 0.4])
    assert scattered["r2"] < 0.9
    assert _law(scattered) == f"no law (5, {scattered['r2']:.2f})"
    assert _law(linear_fit([-0.1], [0.1])) == MISSING  # no fit at all


def test_study_table_fits_80_columns_without_cutting(capsys, monkeypatch):
    """``torsim study protection`` on 80 columns (piped output is given ``PIPE_WIDTH``, here
    80): every header word, unit and value is there whole — none ends in "…"."""
    import pandas as pd

    monkeypatch.setattr("torsim.cli.progress.PIPE_WIDTH", 80)

    from torsim.cli.study_cmd import PROTECTION_COLUMNS, _table

    frame = pd.DataFrame(
        {
            "speed_kmh": [10.0, 20.0],
            "setting": ["off", "on (gain 0.5)"],
            "rides": [32, 32],
            "events": [64, 64],
            "peak_knm": [126.3, 41.2],
            "reduction_pct": [float("nan"), 67.4],
            "traction_kn": [251.2, 240.9],
            "lost_pct": [float("nan"), 4.1],
            "trips": [0, 31],
            "delay_ms": [float("nan"), 0.03125],
        }
    )
    _table("protection", frame, PROTECTION_COLUMNS)  # the command's own columns
    out = capsys.readouterr().out
    assert "…" not in out
    assert max(len(line) for line in out.splitlines()) <= 80
    for word in ("[km/h]", "setting", "|M_t|", "[kNm]", "reduction", "[kN]", "[ms]", "0.0312"):
        assert word in out, word
