"""Result.to_xarray(): the wide frame as a Dataset time × wheelset × side, units attached."""

from __future__ import annotations

import numpy as np
import pytest

from torsim.config.parameters import load_vehicle
from torsim.config.scenario import load_scenario
from torsim.run.simulation import Simulation


@pytest.fixture(scope="module")
def loco_result():
    veh = load_vehicle("br120_loco")
    return Simulation(veh, load_scenario("adhesion_step", [("duration", 0.3)])).run()


def test_every_contact_column_is_its_wheelset_and_side(loco_result):
    frame = loco_result.data
    ds = loco_result.to_xarray()
    assert dict(ds.sizes) == {"wheelset": 4, "side": 2, "time": len(frame)}
    assert list(ds["wheelset"].values) == ["ws1", "ws2", "ws3", "ws4"]
    for name in ("force", "slip_velocity", "mu", "creepage", "wheel_speed"):
        assert ds[name].dims == ("wheelset", "side", "time")
        for ws in ds["wheelset"].values:
            for side in ds["side"].values:
                column = frame[f"{name}_{side}.{ws}"].to_numpy()
                assert np.array_equal(ds[name].sel(wheelset=ws, side=side).values, column)
    np.testing.assert_array_equal(ds["time"].values, frame["time"].to_numpy())
    assert loco_result.data is frame and "force_right.ws3" in frame  # the wide frame unchanged


def test_per_wheelset_and_vehicle_series_and_their_units(loco_result):
    frame = loco_result.data
    ds = loco_result.to_xarray()
    assert ds["axle_torque"].dims == ("wheelset", "time")
    assert np.array_equal(ds["axle_torque"].sel(wheelset="ws2").values, frame["axle_torque.ws2"])
    # each wheelset's own track position: wheelset 1's plus its offset (negative behind it)
    ws = loco_result.wheelsets
    for j, name in enumerate(ws.names):
        expected = frame["position"].to_numpy() + ws.offsets[j]
        assert np.array_equal(ds["position"].sel(wheelset=name).values, expected)
    assert ds["vehicle_speed"].dims == ("time",)
    units = {k: ds[k].attrs["units"] for k in ("force", "slip_velocity", "axle_torque")}
    assert units == {"force": "N", "slip_velocity": "m/s", "axle_torque": "Nm"}
    assert ds["vehicle_speed"].attrs["units"] == "m/s" and ds["time"].attrs["units"] == "s"
    assert ds.attrs["param_hash"] == loco_result.metadata["param_hash"]


def test_the_single_wheelset_is_one_wheelset_named_ws1(br120):
    result = Simulation(br120, load_scenario("adhesion_step", [("duration", 0.2)])).run()
    ds = result.to_xarray()
    assert list(ds["wheelset"].values) == ["ws1"] and list(ds["side"].values) == ["right", "left"]
    left = ds["force"].sel(wheelset="ws1", side="left").values
    assert np.array_equal(left, result.data["force_left"].to_numpy())
