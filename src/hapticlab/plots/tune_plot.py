"""``hapticlab tune --plot``: the Pareto front of stiffness against free-space force.

One panel: the free-space force RMS (N, the free-motion scenario's) on x, the
stiffest stable wall (N/m, log, the design criteria's bisection on slow-push) on y,
each of the tune's feasible trials a faint grey dot; the front (no other feasible
trial both stiffer and freer, the JSON's ``pareto`` table) as steps through its
points, highlighted (gid ``pareto-front``, its points in the table's order, from
the softest); the defaults (a black square, gid ``defaults``) and the tuned
parameters (a red star, gid ``tuned``), both as re-measured. A stiffest wall that is
a bound (``>=``, ``<``) is drawn at its value with a triangle up or down beside it
and said in the legend, as in :mod:`hapticlab.plots.zwidth_plot`.
"""

from __future__ import annotations

from typing import Any

from .style import COLOURS, legend_outside, new_figure

GREY = "#9a9a9a"


def tune_figure(out: dict[str, Any]):
    """The figure of ``out`` (the object of :func:`hapticlab.tune.tuner.tune`)."""
    fig = new_figure(7.5, 4.5)
    ax = fig.add_subplot(1, 1, 1)
    feasible = [t for t in out["trials"] if t["feasible"]]
    if feasible:
        ax.plot([t["free_space_force_rms_N"] for t in feasible],
                [t["stiffness_N_per_m"] for t in feasible], linestyle="none", marker="o",
                markersize=4, color=GREY, alpha=0.45,
                label=f"feasible trials ({len(feasible)} of {len(out['trials'])})",
                gid="feasible-trials")
    front = out["pareto"]
    if front:
        ax.plot([p["free_space_force_rms_N"] for p in front],
                [p["stiffness_N_per_m"] for p in front], drawstyle="steps-post",
                color=COLOURS[0], linewidth=1.8, marker="o", markersize=6,
                label="Pareto front (no feasible trial\nboth stiffer and freer)",
                gid="pareto-front")
    for which, marker, colour, label in (("default", "s", "black", "defaults"),
                                         ("tuned", "*", COLOURS[3], "tuned")):
        m = out["metrics"][which]
        if m["free_space_force"] is None or m["stiffness"] is None:
            continue
        relation = m.get("stiffness_relation", "=")
        bound = {">=": " (at least: the search's top)", "<": " (below the search)"}
        ax.plot([m["free_space_force"]], [m["stiffness"]], linestyle="none", marker=marker,
                markersize=11 if marker == "*" else 8, color=colour,
                label=f"{label}{bound.get(relation, '')}", gid="defaults"
                if which == "default" else "tuned")
        if relation in bound:
            ax.plot([m["free_space_force"]], [m["stiffness"]], linestyle="none",
                    marker="^" if relation == ">=" else "v", markersize=6, color=colour)
    ax.set_yscale("log")
    ax.set_xlabel("free-space force RMS (N), free-motion scenario")
    ax.set_ylabel("stiffest stable wall (N/m)")
    ax.set_title(f"tune {out['architecture']} on {out['device']}\nobjective "
                 f"{out['objective']['name']}, {out['runs']} trials", fontsize=9, loc="left")
    ax.grid(True, which="both", alpha=0.25)
    legend_outside(ax)
    return fig


def plot_tune(out: dict[str, Any], path) -> None:
    """Write :func:`tune_figure` to ``path`` (its suffix picks the format)."""
    from .style import save_figure

    save_figure(tune_figure(out), path)
