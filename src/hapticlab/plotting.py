"""Plots of runs (matplotlib, no screen needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import HapticlabError


def plot_result(result, path: Path) -> Path:
    """Four stacked panels: position, forces, current, duty."""
    import matplotlib.pyplot as plt  # the backend is the caller's (the CLI picks Agg)

    t = result.time
    fig, ax = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    ax[0].plot(t, 1e3 * result["position_m"], label="TCP")
    hand = result["hand_position_m"]
    if np.any(np.isfinite(hand)):
        ax[0].plot(t, 1e3 * hand, "--", label="hand target")
    for wall in result.context.get("walls", ()):
        ax[0].axhline(1e3 * wall, color="k", lw=0.8, ls=":")
    ax[0].set_ylabel("position (mm)")
    ax[0].legend(loc="upper right")
    ax[1].plot(t, result["hand_force_N"], label="hand on TCP")
    ax[1].plot(t, result["environment_force_N"], label="environment (at true x)")
    ax[1].set_ylabel("force (N)")
    ax[1].legend(loc="upper right")
    ax[2].plot(t, result["current_A"], label="true")
    ax[2].plot(t, result["measured_current_A"], label="measured")
    if "controller.current_reference_A" in result.signals:
        ax[2].plot(t, result["controller.current_reference_A"], "--", label="reference")
    ax[2].set_ylabel("current (A)")
    ax[2].legend(loc="upper right")
    ax[3].plot(t, result["duty"])
    ax[3].set_ylabel("duty")
    ax[3].set_xlabel("time (s)")
    title = f"{result.meta.get('device', '')} / {result.meta.get('architecture', '')}"
    fig.suptitle(title)
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=110)
    except OSError as err:
        raise HapticlabError(f"cannot write plot {str(path)!r}: {err.strerror or err}") from None
    finally:
        plt.close(fig)
    return path
