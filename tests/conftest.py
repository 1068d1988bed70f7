"""Shared fixtures: the shipped vehicle, and a CLI runner that captures exit code and streams."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from torsim.config.parameters import DATA_DIR, load_vehicle

BR120_TEXT = (DATA_DIR / "br120.toml").read_text()


@pytest.fixture(scope="session")
def br120():
    return load_vehicle("br120")


def run_cli(*args: str, cwd: Path | None = None, env: dict | None = None):
    """Run ``torsim ARGS`` in a subprocess, as a user would; returns CompletedProcess."""
    return subprocess.run(
        [sys.executable, "-m", "torsim.cli.main", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=600,
    )


def installed_script() -> Path:
    """The ``torsim`` console script of this environment (what a user runs), for the tests
    about the process itself: its exit status, its streams."""
    script = Path(sys.executable).with_name("torsim")
    assert script.exists(), f"{script}: install torsim (pip install -e .)"
    return script


def assert_clean_error(proc, *needles: str) -> None:
    """Exit code 2, one message on stderr naming ``needles``, no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.strip().splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    for needle in needles:
        assert needle in proc.stderr, (needle, proc.stderr)


def rigid_constant_torque_vehicle(torque: float, factor: float = 1e3):
    """The class 120 with a constant motor torque [Nm], no train resistance and every spring
    ``factor`` times stiffer: a rigid drive train, whose start follows the momentum balance."""
    veh = load_vehicle(
        "br120",
        [
            ("control.kind", "constant_torque"),
            ("control.torque", torque),
            ("train.k_roll", 0.0),
            ("train.k_air", 0.0),
        ],
    )
    data = veh.model_dump(mode="python")
    for spring in data["drivetrain"]["springs"].values():
        spring["stiffness"] *= factor
    return type(veh).model_validate(data)
