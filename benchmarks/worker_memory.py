"""What a campaign worker needs: VmHWM (peak resident) and VmPeak (peak address space, what
``--worker-memory`` caps) of a forked worker running the longest case of the built-in campaigns.

    .venv/bin/python -m benchmarks.worker_memory [--campaign NAME --case INDEX]

Without arguments the case with the most integration steps among all built-in campaigns is
run (wet_intervals at 10 km/h: 21.85 s simulated, 218 500 steps). One line per figure.
"""

from __future__ import annotations

import argparse
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor


def _status() -> dict[str, int]:
    """Vm* lines of /proc/self/status [kB]."""
    out = {}
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(("VmPeak", "VmSize", "VmHWM", "VmRSS")):
                out[line.split(":")[0]] = int(line.split()[1])
    return out


def _measure(payload: dict) -> dict:
    from torsim.campaigns.runner import run_case

    before = _status()
    t0 = time.perf_counter()
    result = run_case(payload)
    return {
        "before": before,
        "after": _status(),
        "status": result["status"],
        "wall_s": time.perf_counter() - t0,
    }


def longest_case() -> tuple[str, int]:
    from torsim.campaigns.spec import builtin_campaigns, expand_cases, load_campaign
    from torsim.config.scenario import Scenario

    best = max(
        (Scenario.model_validate(c.scenario).end_time / Scenario.model_validate(c.scenario)
         .step_size, n, c.index)
        for n in builtin_campaigns()
        for c in expand_cases(load_campaign(n))
    )  # fmt: skip
    return best[1], best[2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--campaign")
    parser.add_argument("--case", type=int)
    args = parser.parse_args()
    from torsim.campaigns.runner import _payload
    from torsim.campaigns.spec import expand_cases, load_campaign

    name, index = (args.campaign, args.case) if args.campaign else longest_case()
    spec = load_campaign(name)
    case = next(c for c in expand_cases(spec) if c.index == index)
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork")) as pool:
        m = pool.submit(_measure, _payload(case, spec)).result()
    mib = 1024
    print(f"{name} case {index}: {m['status']} in {m['wall_s']:.1f} s")
    print(f"worker at start: VmSize {m['before']['VmSize'] / mib:.0f} MiB, "
          f"VmRSS {m['before']['VmRSS'] / mib:.0f} MiB")  # fmt: skip
    print(f"worker peak:     VmPeak {m['after']['VmPeak'] / mib:.0f} MiB (address space), "
          f"VmHWM {m['after']['VmHWM'] / mib:.0f} MiB (resident)")  # fmt: skip


if __name__ == "__main__":
    main()
