"""Which wheelset each inertia of a whole vehicle belongs to, and its modes labelled by shape
(torsim/model/vehicle_modes.py)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from torsim.config.parameters import DATA_DIR, load_vehicle
from torsim.model.drivetrain import chain_matrices
from torsim.model.modal import frequencies_scipy
from torsim.model.vehicle_modes import (
    kinetic_shares,
    label_mode,
    localise,
    vehicle_chain_matrices,
    vehicle_coordinates,
    wheelset_torsion_modes,
)

BR120_TEXT = (DATA_DIR / "br120.toml").read_text()
LOCO_TEXT = (DATA_DIR / "br120_loco.toml").read_text()


def levitating_modes(vehicle):
    _, mass, stiff, _ = vehicle_chain_matrices(vehicle)
    w2, phi = scipy.linalg.eigh(stiff, mass)
    return np.sqrt(np.clip(w2, 0, None)) / (2 * np.pi), phi


def test_coordinates_name_wheelset_drivetrain_and_inertia():
    loco = load_vehicle("br120_loco")
    coords = vehicle_coordinates(loco)
    inertias = list(loco.drivetrain.inertias)
    assert len(coords) == 4 * len(inertias)
    assert [c.label for c in coords[:2]] == ["ws1.rotor", "ws1.gear_wheels"]
    assert coords[len(inertias)].label == "ws2.rotor"
    assert {c.drivetrain for c in coords} == {"default"}
    single = vehicle_coordinates(load_vehicle("br120"))
    assert [c.inertia for c in single] == inertias and {c.wheelset for c in single} == {"ws1"}


def test_levitating_vehicle_has_each_drive_train_frequency_four_times():
    loco = load_vehicle("br120_loco")
    freq, _ = levitating_modes(loco)
    _, mass, stiff, _ = chain_matrices(loco.drivetrain)
    single = frequencies_scipy(mass, stiff)
    elastic = single > 1.0  # the rigid-body mode is numerically ~1e-6 Hz
    np.testing.assert_allclose(freq[4:], np.repeat(single[elastic], 4), rtol=1e-9)
    assert np.all(freq[:4] < 1e-3)


def test_localise_untangles_a_mixed_cluster():
    """The four 50.76 Hz modes mixed by a random rotation: localise gives one vector per
    wheelset, each entirely in it, the frequency kept; each is that wheelset's torsion mode."""
    loco = load_vehicle("br120_loco")
    freq, phi = levitating_modes(loco)
    cluster = np.flatnonzero(np.abs(freq - 50.76) < 0.5)
    assert len(cluster) == 4
    rotation, _ = np.linalg.qr(np.random.default_rng(3).normal(size=(4, 4)))
    mixed = phi[:, cluster] @ rotation
    assert max(label_mode(loco, mixed[:, j]).wheelset_share for j in range(4)) < 0.99
    loc = localise(loco, mixed)
    labels = [label_mode(loco, loc[:, j]) for j in range(4)]
    assert sorted(lab.wheelset for lab in labels) == ["ws1", "ws2", "ws3", "ws4"]
    assert min(lab.wheelset_share for lab in labels) > 1 - 1e-9
    _, mass, stiff, _ = vehicle_chain_matrices(loco)
    for j in range(4):
        v = loc[:, j]
        assert np.sqrt(v @ stiff @ v / (v @ mass @ v)) / (2 * np.pi) == pytest.approx(50.76, 1e-3)
    order = wheelset_torsion_modes(loco, loc)
    assert [labels[m].wheelset for m in order] == ["ws1", "ws2", "ws3", "ws4"]
    assert labels[order[0]].axle_shares[0] == pytest.approx(0.81, abs=0.01)  # as the article's


def test_own_drive_train_gets_its_own_torsion_mode(tmp_path):
    """ws4 with a 30 % stiffer axle: its torsion mode is found by shape, above the others'."""
    dt = BR120_TEXT[BR120_TEXT.index("[drivetrain]") : BR120_TEXT.index("[wheel]")]
    stiff = dt.replace("[drivetrain", "[drivetrains.stiff").replace(
        "stiffness = 7.06e6", "stiffness = 9.18e6"
    )
    ws4 = 'position = -6.5           # [C] -5.1 - 1.4\nload = 103.0e3\ndrivetrain = "default"'
    assert ws4 in LOCO_TEXT
    path = tmp_path / "own.toml"
    path.write_text(LOCO_TEXT.replace(ws4, ws4.replace('"default"', '"stiff"')) + "\n" + stiff)
    vehicle = load_vehicle(str(path))
    freq, phi = levitating_modes(vehicle)
    modes = wheelset_torsion_modes(vehicle, phi)
    assert [label_mode(vehicle, phi[:, m]).wheelset for m in modes] == ["ws1", "ws2", "ws3", "ws4"]
    assert freq[modes[3]] > 1.05 * freq[modes[0]]
    assert freq[modes[0]] == pytest.approx(50.76, rel=1e-3)
    assert kinetic_shares(vehicle, phi[:, modes[3]])[3] > 0.999
