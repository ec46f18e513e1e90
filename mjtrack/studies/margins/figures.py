"""The region figure of a two-direction margins search: every level, the boundary along the rays, the witnesses."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _amount(m, value, k: int) -> float:
    """Direction k's coordinate of a point's values: the key's value (a scalar key), else the distance moved."""
    d = m.directions[k]
    v = value[d.key] if isinstance(value, dict) else value
    if np.ndim(d.start) == 0:
        return float(v)
    return float(np.dot(np.subtract(v, d.start), np.subtract(d.stop, d.start)) / d.span)


def _point(m, entry: dict, key: str):
    """(x, y) of ``entry[key]`` (a direction's or a ray's value), the other direction at its nominal value."""
    v = entry[key]
    if v is None:
        return None
    if "weights" in entry:
        return _amount(m, v, 0), _amount(m, v, 1)
    k = [d.name for d in m.directions].index(entry["name"].split("--")[0])
    nominal = [_amount(m, m.directions[j].start if np.ndim(m.directions[j].start) == 0 else
                       list(m.directions[j].start), j) for j in (0, 1)]
    nominal[k] = _amount(m, v, k)
    return tuple(nominal)


def draw_region(out: Path, m, result: dict) -> list[Path]:
    """figures/region.png (region-OBJECTIVE.png for each of several): held levels (green), broken ones (red),
    the held boundary, the witnesses."""
    return [_region(out, m, result, o, "region.png" if len(m.objectives) == 1 else f"region-{o}.png")
            for o in m.objectives]


def _region(out: Path, m, result: dict, objective: str, name: str) -> Path:
    from ...outputs import files
    from ...outputs.figures import subplots

    fig, ax = subplots(figsize=(6.4, 5.2))
    entries = [e for e in (*result["directions"], *result["rays"]) if e["objective"] == objective]
    colours = {"held": "tab:green", "broken": "tab:red", "undecided": "tab:gray"}
    for e in entries:
        for lv in e["levels"]:
            xy = _point(m, {**e, "value": lv["value"]}, "value")
            ax.plot(*xy, "o" if lv["outcome"] == "held" else "x", ms=3.5, color=colours[lv["outcome"]], alpha=0.6)
    ends = [(float(np.arctan2(e["weights"][m.directions[1].name], e["weights"][m.directions[0].name]))
             if "weights" in e else (0.0 if e["name"].split("--")[0] == m.directions[0].name else np.pi / 2),
             _point(m, e, "held_up_to"))
            for e in entries if e["held_up_to"] is not None]  # ordered by the path's angle in the directions' cube
    boundary = [xy for _, xy in sorted(ends)]
    if len(boundary) > 1:
        ax.plot(*np.array(boundary).T, "-", color="tab:green", lw=1.2, label="farthest held")
    wit = [_point(m, e, "broken_at") for e in entries if e["broken_at"] is not None]
    if wit:
        ax.plot(*np.array(wit).T, "*", ms=10, color="tab:red", label="witnesses (nearest broken)")
    ax.plot(*_point(m, entries[0], "from"), "ks", label="nominal")
    ax.set_xlabel(m.directions[0].name)
    ax.set_ylabel(m.directions[1].name)
    for direction, axis in zip(m.directions, (ax.xaxis, ax.yaxis)):
        if direction.key == "controller.rate":  # its lattice is 1/(k dt): even in the period, so log-spaced in the rate
            (ax.set_xscale if axis is ax.xaxis else ax.set_yscale)("log")
    ax.set_title(f"{result['margins']}: {objective}\n{result['held_means']}", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return files.savefig(fig, out, f"figures/{name}", dpi=110)
