"""One run as a figure (``hapticlab simulate --plot``): position, forces, current, duty.

Every panel's legend sits to its right, outside the data. Wherever the drive
is at a limit the panels are shaded: the amplifier's voltage saturated (the
``saturated`` flag), the current at its limit (``current_limited``) and the
TCP against an end stop (``at_end_stop``), each keyed in the top legend with
the share of the run it covers. The current reference is drawn beneath
the measured current (wider, lighter, behind it), so that the measurement
reads over it. The duty panel shows what the controller commands beside what
the amplifier applies, which is the command clipped to [-1, 1]
(:func:`hapticlab.device.amplifier.duty_to_voltage`): the columns
``duty_commanded`` and ``duty_applied`` when the result has them, else the
older ``duty`` column (the commanded value) and its clipped copy.
"""

from __future__ import annotations

import numpy as np

from .compare_plot import INSIDE_COLOUR, WALL_COLOUR, walls_of
from .style import legend_outside, new_figure, shade, value_range

SATURATED_COLOUR = "#ffb000"
CURRENT_LIMIT_COLOUR = "#b05cff"
END_STOP_COLOUR = "#7f7f7f"
REFERENCE_COLOUR = "#9ecae1"


def duties(result) -> tuple[np.ndarray, np.ndarray]:
    """``(commanded, applied)`` duty of a run (module docstring)."""
    signals = result.signals
    commanded = signals.get("duty_commanded", signals.get("duty"))
    if commanded is None:
        raise KeyError("the result has neither 'duty_commanded' nor 'duty'")
    applied = signals.get("duty_applied")
    if applied is None:
        applied = np.clip(commanded, -1.0, 1.0)  # what the amplifier applies
    return np.asarray(commanded, dtype=float), np.asarray(applied, dtype=float)


def _limits(result):
    """``(label, mask, colour, hatch)`` of each drive limit the run reaches."""
    out = []
    for name, words, colour, hatch in (
            ("saturated", "voltage saturated", SATURATED_COLOUR, None),
            ("current_limited", "current at its limit", CURRENT_LIMIT_COLOUR, "//"),
            ("at_end_stop", "TCP at an end stop", END_STOP_COLOUR, "\\\\")):
        if name in result.signals:
            mask = np.asarray(result[name]) > 0.5
            if mask.any():
                out.append((f"{words} ({100 * mask.mean():.3g}% of the run)", mask, colour,
                            hatch))
    return out


def run_figure(result):
    """The figure of one :class:`~hapticlab.engine.result.SimulationResult`."""
    t = result.time
    fig = new_figure(11.0, 9.0)
    ax = fig.subplots(4, 1, sharex=True)
    limits = _limits(result)
    for n, panel in enumerate(ax):
        for label, mask, colour, hatch in limits:
            # keyed once, in the top panel's legend; the shading is on every panel
            shade(panel, t, mask, facecolor=colour, alpha=0.25, hatch=hatch, edgecolor=colour,
                  label=label if n == 0 else None, zorder=0, gid="limit")

    ax[0].plot(t, 1e3 * result["position_m"], color="#1f77b4", label="TCP", zorder=3)
    hand = np.asarray(result["hand_position_m"], dtype=float)
    if np.any(np.isfinite(hand)):
        ax[0].plot(t, 1e3 * hand, color="0.3", linestyle="--", label="hand target", zorder=2)
    walls = walls_of(result)
    # the walls' insides are drawn to far beyond the data: the range is the data's
    ylim = value_range([1e3 * result["position_m"], 1e3 * hand, [1e3 * p for p, _ in walls]])
    for i, (pos, side) in enumerate(walls):
        surface, far = 1e3 * pos, 1e3 * pos + side * 1e9
        ax[0].axhspan(min(surface, far), max(surface, far), color=INSIDE_COLOUR, zorder=0,
                      label="inside a wall" if i == 0 else None, gid="wall-inside")
        surfaces = ", ".join(f"{1e3 * p:+g}" for p, _ in walls)
        ax[0].axhline(surface, color=WALL_COLOUR, linewidth=1.2, zorder=1, gid="wall",
                      label=f"wall surface ({surfaces} mm)" if i == 0 else None)
    if ylim is not None:
        ax[0].set_ylim(*ylim)
    ax[0].set_ylabel("position (mm)")

    ax[1].plot(t, result["hand_force_N"], color="#d62728", label="hand on TCP", zorder=3)
    ax[1].plot(t, result["environment_force_N"], color="#2ca02c", linestyle="--",
               label="environment (at true x)", zorder=2)
    ax[1].set_ylabel("force (N)")

    if "controller.current_reference_A" in result.signals:
        ax[2].plot(t, result["controller.current_reference_A"], color=REFERENCE_COLOUR,
                   linewidth=3.0, zorder=1, label="reference", gid="reference")
    ax[2].plot(t, result["measured_current_A"], color="#1f77b4", linewidth=1.1, zorder=3,
               label="measured", gid="measured")
    ax[2].plot(t, result["current_A"], color="#ff7f0e", linestyle="--", linewidth=0.9,
               zorder=2, label="true", gid="true")
    ax[2].set_ylabel("current (A)")

    commanded, applied = duties(result)
    ax[3].plot(t, commanded, color="0.55", linestyle="--", linewidth=1.0, zorder=2,
               label="commanded (controller)", gid="duty_commanded")
    ax[3].plot(t, applied, color="#9467bd", linewidth=1.2, zorder=3,
               label="applied (amplifier, clipped to +-1)", gid="duty_applied")
    for level in (-1.0, 1.0):
        ax[3].axhline(level, color="k", linewidth=0.6, linestyle=":", zorder=1)
    ax[3].set_ylabel("duty")
    ax[3].set_xlabel("time (s)")
    for panel in ax:
        legend_outside(panel, fontsize=8)
    fig.suptitle(f"{result.meta.get('device', '')} / {result.meta.get('architecture', '')}"
                 + ("; shaded: the drive at a limit" if limits else ""), fontsize=10)
    return fig
