"""Write one run's results as a run directory: into a marked temporary, then published in one rename."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..support.logformat import describe
from . import files, rundir, summary as summary_io


def save_run(out: Path, result, summary: dict, scenario_text: str, name: str, force: bool,
             figures: bool = True, report: bool = True, shown_as: Path | None = None) -> None:
    """Write log.csv (with log.columns.json: each column's unit and meaning), summary.json, scenario.toml (and
    frames.npy, figures/, report.html) and publish them at
    ``out``; the report's commands name ``shown_as`` (default ``out``: a comparison writes into its temporary).

    Never leaves a half-written ``out``: on any failure the temporary is removed, and a target that
    appeared meanwhile raises OutputError naming where the results were kept.
    """
    tmp = rundir.make_temp(out)
    try:
        summary_io.write_log(tmp, "log.csv", result)
        # log.csv's header stays one line of names (any CSV reader takes it); units and frames go beside it
        files.write(tmp, "log.columns.json", json.dumps(describe(result.columns), indent=1) + "\n")
        summary_io.write_summary(tmp, "summary.json", summary)
        files.write(tmp, "scenario.toml", scenario_text)
        if result.frames is not None:
            with files.opened(tmp, "frames.npy") as f:
                np.save(f, result.frames)
        if figures and len(result.log):  # a run whose controller died before its first row has none to draw
            from .figures import write_figures

            write_figures(tmp, result.columns, result.log, name, summary.get("theorem1"))
        if report:
            from . import report as report_page

            report_page.write(tmp, "run", shown_as=shown_as or out)
        rundir.mark_run(tmp, scenario=name, status=summary["status"])
        rundir.publish(tmp, out, force)
    except OSError as exc:  # a full disk, a quota, a vanished mount: the run's results cannot be kept
        rundir.discard(tmp)
        if isinstance(exc, rundir.OutputError):
            raise
        raise rundir.OutputError(f"could not write the results of this run beside {out} ({exc.strerror or exc}); "
                                 "nothing was kept") from None
    except BaseException:
        rundir.discard(tmp)
        raise
