"""``mjtrack compare``: one scenario under several controllers, side by side, with the same metrics.

Each controller runs the scenario's reference, start, plant and disturbances. The scenario's
own controller keeps its ``[controller]`` table; a shipped baseline (``protocol.BUILTIN``) runs
with its published defaults, and keeps the scenario's ``controller.rate`` and its nominal-model
mismatch ``[controller.model]``, so every controller knows the vehicle equally well. The directory holds
one run directory per controller (as ``mjtrack run`` writes it), ``comparison.json`` with each
one's summary metrics, and ``comparison.png``: their paths and their ||p - p_d|| over time. It
is written in a marked temporary and published whole.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np

from ..support import _signals
from ..control import protocol
from ..errors import ConfigError

#: The metrics of summary.json that comparison.json lists for each controller (``theorem1``: the paper's
#: law's verdict, null for the others).
METRICS = ("status", "message", "final_position_error_m", "mean_position_error_last_10pct_m", "max_position_error_m",
           "max_abs_u1", "max_abs_u2", "steps", "wall_time_s", "theorem1")


def variants(raw: dict, names: list[str]) -> list[tuple[str, dict]]:
    """(controller name, scenario) for each name; ConfigError naming ``--controllers`` for one that cannot run."""
    accepted = sorted({raw["controller"]["type"], *protocol.BUILTIN})
    if not names or len(set(names)) != len(names):
        raise ConfigError("--controllers", f"expected distinct names, comma-separated, from {', '.join(accepted)}")
    out = []
    for name in names:
        scen = copy.deepcopy(raw)
        try:
            scen["controller"] = protocol.switched(scen["controller"], name)
        except ConfigError as exc:
            raise ConfigError("--controllers", exc.message) from None
        out.append((name, scen))
    return out


def _build(scenario, name: str, scen: dict, raw: dict):
    """The setup of one variant; a baseline that cannot serve this vehicle names ``--controllers``."""
    try:
        return scenario.build(scen)
    except ConfigError as exc:
        if name == raw["controller"]["type"] or exc.key != "controller.type":
            raise
        raise ConfigError("--controllers", f"{name}: {exc.message}") from None


def compare(raw: dict, names: list[str], out: Path, plant: str = "mujoco", force: bool = False,
            figures: bool = True, progress=None, report: bool = True) -> dict:
    """Run ``raw`` under each controller of ``names`` and publish the comparison at ``out``; returns comparison.json.

    ``progress(name, steps)``, if given, makes a bar for each controller's run: ``.to(done)`` and ``.close()``.
    """
    from ..inputs import provenance, scenario
    from ..api import simulate
    from ..outputs import files, rundir
    from ..outputs.save import save_run
    from ..sim.runner import make_plant

    runs = variants(raw, names)
    with _signals.before_writing():  # every scenario is checked before anything is written or run
        setups = [(name, scen, _build(scenario, name, scen, raw)) for name, scen in runs]
    rundir.clean_stale(out)
    tmp = rundir.make_temp(out)
    try:
        record = {"scenario": raw["name"], "plant": plant, "controllers": {}}
        inputs = dict.fromkeys(f for _, _, setup in setups for f in provenance.input_files(setup))
        results = []
        for name, scen, setup in setups:
            bar = progress(name, setup.n_steps) if progress else None
            try:
                result, summary = simulate(setup, plant, engine=make_plant(setup, plant),
                                           progress=bar.to if bar else None)
            finally:
                if bar is not None:
                    bar.close()
            save_run(tmp / name, result, summary, scenario.dumps(scen), setup.name, False, figures=figures,
                     report=report, shown_as=out / name)
            record["controllers"][name] = {k: summary[k] for k in METRICS if k in summary}
            results.append((name, result))
        record["provenance"] = provenance.record(inputs, {k: v for _, _, setup in setups
                                                          for k, v in setup.input_sha256.items()})
        files.write(tmp, "comparison.json", json.dumps(record, indent=2, allow_nan=False, default=float) + "\n")
        if figures:
            _figure(tmp, results, raw["name"])
        if report:
            from ..outputs import report as report_page

            report_page.write(tmp, "comparison", shown_as=out)
        rundir.mark_run(tmp, kind="comparison", scenario=raw["name"], controllers=names)
        rundir.publish(tmp, out, force, kind="comparison")
    except BaseException:
        rundir.discard(tmp)
        raise
    return record


def _figure(directory: Path, results, title: str) -> None:
    from ..outputs import files
    from ..outputs.figures import subplots

    fig, (paths, errors) = subplots(1, 2, figsize=(11, 4.6), margins=dict(left=0.07, right=0.98, bottom=0.12,
                                                                         top=0.9, wspace=0.25))
    first = results[0][1]
    paths.plot(first.column("x_d"), first.column("y_d"), "--", color="0.4", label="reference $p_d$")
    for name, res in results:
        paths.plot(res.column("x"), res.column("y"), label=name)
        errors.semilogy(res.column("t"), np.maximum(res.position_error(), 1e-16), label=name)
    paths.set_xlabel("x [m]")
    paths.set_ylabel("y [m]")
    paths.set_aspect("equal", adjustable="datalim")
    paths.legend(fontsize=8)
    paths.set_title(f"paths — {title}")
    errors.set_xlabel("t [s]")
    errors.set_ylabel("||p - p_d|| [m]")
    errors.grid(True, alpha=0.3)
    errors.legend(fontsize=8)
    errors.set_title("position error")
    files.savefig(fig, directory, "comparison.png", dpi=110)
