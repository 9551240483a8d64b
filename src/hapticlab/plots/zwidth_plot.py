"""The Z-width map of ``hapticlab zwidth --plot``: the stable region and its boundary.

For each map (one architecture), the region mapped as stable, from the
bottom of the map's stiffness grid (``stiffness_grid[0]``) up to the simulated
boundary, ``K_grid,min <= K <= K_max(B)``, is shaded, as steps centred on the
mapped values of ``B`` (the map's area joins the points by the trapezoid rule
instead; the steps draw nothing between a point and a neighbour that was never
mapped). Below the lowest grid nothing was simulated: that band is hatched
grey, "not mapped", never shaded as stable. The y range spans what is drawn
(the grids, the boundary points, the analytic bounds), widened by a quarter
decade each side.
Each boundary point is drawn by its relation
(:class:`hapticlab.analysis.estimate.Estimate`):

==============  ===============================================================
``=``           filled circle at the value, joined to its exact neighbours
``>=``          triangle pointing up at the grid's top: stable over the whole
                grid, the true bound is beyond the search range (the shading
                reaches the grid's top and stops there)
``<``           triangle pointing down at the grid's bottom: unstable already at
                the softest wall, nothing shaded above it
``undecided``   hollow diamond on the bottom edge of the plot: no value
==============  ===============================================================

Beside them, for the device reduced to its mass and damping, the exact
linear bound (dashed) and Colgate and Schenkel's passivity bound (dotted); a
passivity bound of zero (no stiffness is passive) is a cross on the bottom
edge instead of vanishing from the log axis.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .style import COLOURS, legend_outside, new_figure

#: marker, its fill, and what it means, by relation
RELATION_MARKERS = {
    "=": ("o", "full", "boundary point (largest stable K on the grid, to one grid step)"),
    ">=": ("^", "full", "at least: stable over the whole grid (beyond the search range)"),
    "<": ("v", "full", "below the grid: unstable already at its softest wall"),
    "undecided": ("D", "none", "undecided: no value (drawn on the bottom edge)"),
}


def _exact(points, key) -> list[float]:
    return [p[key].value if p[key].exact and p[key].value > 0 else np.nan for p in points]


def _grid_bottom(zmap) -> float:
    """The softest wall simulated (N/m): the map's ``stiffness_grid[0]``; for a map
    without its grid, the smallest boundary value (which lies on the grid)."""
    grid = zmap.get("stiffness_grid")
    if grid:
        return float(grid[0])
    return min(p["max_stiffness"].value for p in zmap["boundary"]
               if p["max_stiffness"].value is not None)


def _drawn_range(ax, also: list[float]) -> tuple[float, float]:
    """``(low, high)`` of the positive finite y values of ``ax``'s lines drawn in data
    coordinates and of ``also``, a quarter decade beyond each end (log axis)."""
    ys = list(also)
    for line in ax.get_lines():
        gid = line.get_gid() or ""
        if gid == "no-passive" or gid.endswith(":undecided"):
            continue  # drawn on the axes' bottom edge, not at a value
        y = np.asarray(line.get_ydata(), dtype=float)
        ys += y[np.isfinite(y) & (y > 0)].tolist()
    pad = 10.0 ** 0.25
    return min(ys) / pad, max(ys) * pad


def zwidth_figure(maps: list[dict[str, Any]]):
    """The figure of one or more :func:`hapticlab.analysis.zwidth.zwidth` maps."""
    from matplotlib.transforms import blended_transform_factory

    fig = new_figure(11.5, 5.5)
    ax = fig.subplots()
    grid_bottom = [_grid_bottom(z) for z in maps]
    edge = blended_transform_factory(ax.transData, ax.transAxes)

    for i, zmap in enumerate(maps):
        colour = COLOURS[i % len(COLOURS)]
        pts = zmap["boundary"]
        arch = zmap["architecture"]
        B = np.array([p["virtual_damping_Ns_per_m"] for p in pts], dtype=float)
        relation = [p["max_stiffness"].relation for p in pts]
        value = np.array([np.nan if p["max_stiffness"].value is None else
                          p["max_stiffness"].value for p in pts], dtype=float)
        # the stable region: from the grid's bottom (nothing below it was simulated) up to
        # the value ("=", ">="), nothing where "<", a gap undecided
        bottom = grid_bottom[i]
        top = np.where([r in ("=", ">=") for r in relation], value,
                       np.where([r == "<" for r in relation], bottom, np.nan))
        # steps centred on each B: the map knows K_max at its B values only, and a slope
        # between a point below the grid and its neighbour would draw a region never mapped
        ax.fill_between(B, bottom, top, step="mid", color=colour, alpha=0.18, linewidth=0.0,
                        label=f"{arch}: stable region (under the boundary, mapped from "
                        f"{bottom:.3g} N/m)",
                        gid=f"region:{arch}")
        ax.plot(B, _exact(pts, "max_stiffness"), color=colour, linewidth=1.4, zorder=3,
                gid=f"boundary:{arch}")
        for rel, (marker, fill, words) in RELATION_MARKERS.items():
            sel = [j for j, r in enumerate(relation) if r == rel]
            if not sel:
                continue
            if rel == "undecided":
                ys, transform = [0.02] * len(sel), edge
            else:
                ys, transform = value[sel], ax.transData
            ax.plot(B[sel], ys, marker=marker, linestyle="none", color=colour, markersize=8,
                    fillstyle=fill, markeredgewidth=1.4, transform=transform, zorder=4,
                    clip_on=False, label=f"{arch}: {words}", gid=f"point:{arch}:{rel}")

    ref = maps[0]["boundary"]
    B = [p["virtual_damping_Ns_per_m"] for p in ref]
    ax.plot(B, _exact(ref, "stable_max_stiffness"), "k--", zorder=2,
            label="exact linear bound, device reduced to (m, b)", gid="exact-linear")
    ax.plot(B, _exact(ref, "passive_max_stiffness"), "k:", zorder=2,
            label="passivity bound (Colgate and Schenkel 1997)", gid="passivity")
    none = [p["virtual_damping_Ns_per_m"] for p in ref
            if p["passive_max_stiffness"].value == 0]
    if none:
        ax.plot(none, [0.02] * len(none), "kx", linestyle="none", transform=edge,
                clip_on=False, label="passivity: no stiffness is passive", gid="no-passive")
    ax.set_yscale("log")
    low, high = _drawn_range(ax, grid_bottom)
    ax.set_ylim(low, high)
    lowest = min(grid_bottom)
    below = ("below the stiffness grid" if len(set(grid_bottom)) == 1
             else "below every map's stiffness grid")
    ax.axhspan(low, lowest, facecolor="none", edgecolor="0.6", hatch="///", linewidth=0.0,
               zorder=0, label=f"not mapped: {below} ({lowest:.3g} N/m)", gid="not-mapped")
    ax.set_xlabel("virtual damping B (N*s/m)")
    ax.set_ylabel("largest stable stiffness K (N/m)")
    ax.set_title(f"Z-width on {maps[0]['device']} at T = {maps[0]['period_s'] * 1e3:g} ms")
    legend_outside(ax, fontsize=8)
    return fig
