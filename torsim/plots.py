"""The article's figures, from a Result, a modal analysis or the database. PNG, units on axes."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # never a display: these machines have none
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_mode_shapes(result, path: Path, modes: tuple[int, ...] | None = None) -> Path:
    """Standardised amplitudes per drive-train component, one panel per mode (article Fig. 8)."""
    if modes is None:
        modes = tuple(range(1, len(result.frequencies_hz)))  # skip the rigid-body mode
    fig, axes = plt.subplots(len(modes), 1, figsize=(8, 1.9 * len(modes) + 0.6), sharex=True)
    axes = np.atleast_1d(axes)
    x = np.arange(len(result.coordinates))
    for ax, m in zip(axes, modes, strict=True):
        amp = np.asarray(result.mode_shapes[m])
        colors = ["tab:red" if a < 0 else "tab:blue" for a in amp]
        ax.bar(x, amp, color=colors)
        ax.axhline(0, color="k", lw=0.8)
        ax.set_ylim(-1.15, 1.15)
        ax.set_ylabel("amplitude [-]")
        ax.set_title(
            f"mode {m + 1}: f = {result.frequencies_hz[m]:.2f} Hz, "
            f"ζ = {result.damping_ratios[m]:.4f}",
            fontsize=10,
        )
        ax.grid(axis="y", alpha=0.3)
    axes[-1].set_xticks(x, [c.replace("_", " ") for c in result.coordinates], rotation=15)
    axes[-1].set_xlabel("drive-train component (rotor → left wheel), angles wheel side [rad/rad]")
    return _save(fig, path)
