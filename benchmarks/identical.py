"""Bit-identical results across a refactoring: full Result frames and campaign case hashes.

Runs six short cases through the public API only (``torsim.load_vehicle``,
``torsim.load_scenario``, ``torsim.Simulation``) — so the same script runs on a tree before and
after a change of the package's layout — saves each full ``Result.data`` frame to parquet and
the case hashes of every built-in campaign to JSON, and compares two such folders exactly
(``pandas.testing.assert_frame_equal`` with ``check_exact=True``; hashes equal)::

    python benchmarks/identical.py save BASELINE_DIR      # on the tree before the change
    python benchmarks/identical.py save AFTER_DIR         # on the tree after it
    python benchmarks/identical.py compare BASELINE_DIR AFTER_DIR

Each case runs with the compiled coupling where it is built and, with ``--python``, with the
Python coupling as well (``TORSIM_COUPLING=python``), so that both paths are held. Durations
are short (0.3–0.6 s simulated): the frames are compared sample by sample, not summarised.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

# name: (vehicle, vehicle overrides, scenario, scenario overrides)
CASES: dict[str, tuple[str, list, str, list]] = {
    "acceleration": ("br120", [], "acceleration", [("scenario.duration", 0.5)]),
    "adhesion_step": ("br120", [], "adhesion_step", [("scenario.duration", 0.6)]),
    "wet_ride": ("br120", [], "wet_ride", [("scenario.duration", 0.6)]),
    "transient_creep": (
        "br120",
        [("contact.transient", True)],
        "adhesion_step",
        [("scenario.duration", 0.4)],
    ),
    "nose_suspended": ("nose_suspended", [], "adhesion_step", [("scenario.duration", 0.4)]),
    "br120_loco_acceleration": ("br120_loco", [], "acceleration", [("scenario.duration", 0.3)]),
}


def save_frames(out: Path, suffix: str = "") -> None:
    """Run every case in this process and write ``<case><suffix>.parquet`` to ``out``."""
    import torsim

    out.mkdir(parents=True, exist_ok=True)
    for name, (vehicle, vset, scenario, sset) in CASES.items():
        veh = torsim.load_vehicle(vehicle, vset)
        scen = torsim.load_scenario(scenario, sset)
        result = torsim.Simulation(veh, scen).run()
        result.data.to_parquet(out / f"{name}{suffix}.parquet")
        print(
            f"{name}{suffix}: {len(result.data)} rows × {result.data.shape[1]} columns", flush=True
        )


def save_hashes(out: Path) -> None:
    """Case hashes of every built-in campaign (``torsim campaign list``'s names)."""
    from torsim.campaigns.spec import BUILTIN_DIR, expand_cases, load_campaign

    hashes = {}
    for path in sorted(BUILTIN_DIR.glob("*.toml")):
        spec = load_campaign(path.stem)
        hashes[path.stem] = [c.param_hash for c in expand_cases(spec, check_runnable=False)]
    (out / "case_hashes.json").write_text(json.dumps(hashes, indent=1))
    print(f"case hashes: {sum(map(len, hashes.values()))} cases of {len(hashes)} campaigns")


def compare(base: Path, after: Path) -> int:
    """0 if every frame and every hash in ``base`` is equal in ``after``, else 1."""
    import pandas as pd

    failed = 0
    for path in sorted(base.glob("*.parquet")):
        other = after / path.name
        try:
            pd.testing.assert_frame_equal(
                pd.read_parquet(path), pd.read_parquet(other), check_exact=True
            )
            print(f"identical  {path.stem}")
        except (AssertionError, FileNotFoundError) as exc:
            failed += 1
            print(f"DIFFERENT  {path.stem}: {str(exc).splitlines()[0:3]}")
    a = json.loads((base / "case_hashes.json").read_text())
    b = json.loads((after / "case_hashes.json").read_text())
    same = a == b
    failed += not same
    print(("identical" if same else "DIFFERENT") + "  case hashes")
    return 1 if failed else 0


def main(argv: list[str]) -> int:
    if len(argv) >= 2 and argv[0] == "save":
        out = Path(argv[1])
        save_frames(out)
        save_hashes(out)
        if "--python" in argv:
            env = {**os.environ, "TORSIM_COUPLING": "python"}
            code = (
                "import sys; sys.path.insert(0, sys.argv[1]); import identical; "
                "from pathlib import Path; identical.save_frames(Path(sys.argv[2]), '.python')"
            )
            here = str(Path(__file__).parent)
            subprocess.run([sys.executable, "-c", code, here, str(out)], env=env, check=True)
        return 0
    if len(argv) == 3 and argv[0] == "compare":
        return compare(Path(argv[1]), Path(argv[2]))
    print(__doc__)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
