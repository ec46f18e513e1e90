"""The fifteenth and sixteenth hostile passes' findings, each at its choke point.

- Pass 15: ``mjtrack plot`` and ``render`` drew from a log.csv or summary.json edited in a directory mjtrack
  marked, and listed what they drew there as mjtrack's. What a command draws into a marked directory is now drawn
  only from files its manifest lists with the hash they have (``files.check_sources``); ``report`` refuses an
  edited record and leaves out any other edited file it would show.
- Pass 16: a library's warning (numpy's overflow in a check that refuses the value on the next line) made a bad
  input's one line three. The CLI runs every command with Python's warnings off (``cli.main``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mjtrack.outputs import files

from conftest import ROOT, SCENARIOS, rehash, run_cli
from test_hostile_outputs import fake_run, snapshot

SETTINGS = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

EDITS = {
    "a byte appended": lambda b: b + b"\n",
    "the first byte changed": lambda b: bytes([b[0] ^ 1]) + b[1:],
    "cut in half": lambda b: b[: len(b) // 2],
    "emptied": lambda b: b"",
}


def _log_text() -> str:
    from mjtrack.outputs.summary import core_columns

    cols = core_columns(2)
    return ",".join(cols) + "\n" + "\n".join(",".join([f"{t:.1f}"] + ["0.5"] * (len(cols) - 1)) for t in (0, 0.5, 1)) + "\n"


def _a_run(path):
    return fake_run(path, {"log.csv": _log_text(), "summary.json": json.dumps({"duration_s": 1.0, "steps": 1000}),
                           "scenario.toml": 'vehicle = "hovercraft"\n', "figures/figure1_xy.png": "png",
                           "report.html": "<html></html>\n"})


def _a_campaign(path):
    return fake_run(path, {"runs.csv": "sample,status\n0,ok\n", "campaign-meta.json": "{}\n",
                           "traces.npz": "npz", "campaign.json": "{}\n"}, kind="campaign")


#: What each command draws from: (command, the kind of directory, the files it reads).
SOURCES = [("plot", _a_run, ("log.csv", "summary.json", "scenario.toml")),
           ("render", _a_run, ("log.csv", "summary.json", "scenario.toml")),
           ("report", _a_run, ("summary.json",)),
           ("plot", _a_campaign, ("runs.csv", "campaign-meta.json", "traces.npz"))]


@SETTINGS
@given(which=st.sampled_from(SOURCES), data=st.data(), edit=st.sampled_from(sorted(EDITS)))
def test_nothing_is_drawn_into_a_marked_directory_from_a_file_edited_there(tmp_path_factory, capsys, which, data, edit):
    command, make, sources = which
    rel = data.draw(st.sampled_from(sources))
    where = tmp_path_factory.mktemp("e")
    d = make(where / "d")
    (d / rel).write_bytes(EDITS[edit]((d / rel).read_bytes()))
    before = snapshot(where)
    extra = ["--video", str(where / "v.gif"), "--size", "32x24"] if command == "render" else []
    code, out, err = run_cli([command, str(d), *extra], capsys)
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert f"{d / rel}: was changed after mjtrack wrote it" in err, err
    assert snapshot(where) == before  # nothing drawn, nothing listed, no video

    # the same file as the manifest vouches for it (a user who rehashes it), or in a directory without the mark:
    # its own reader judges it, never this check
    rehash(d, rel)
    code, _, err = run_cli([command, str(d), *extra], capsys)
    assert "was changed after mjtrack wrote it" not in err, err
    loose = where / "loose"
    shutil.copytree(d, loose)
    (loose / files.RUN_MARK).unlink()
    (loose / rel).write_bytes(EDITS[edit]((loose / rel).read_bytes()))
    shutil.rmtree(loose / "figures", ignore_errors=True)  # plot refuses to overwrite figures of an unmarked directory
    code, _, err = run_cli([command, str(loose), *extra], capsys)
    assert "was changed after mjtrack wrote it" not in err, err


def test_a_report_leaves_out_a_figure_edited_in_its_directory_and_says_so(tmp_path, capsys):
    d = _a_run(tmp_path / "d")
    (d / "figures" / "figure1_xy.png").write_bytes(b"not mjtrack's")
    code, _, err = run_cli(["report", str(d)], capsys)
    assert code == 0 and "left out" in err and "figure1_xy.png: was changed after mjtrack wrote it" in err, err
    assert b"figures/figure1_xy.png" not in (d / "report.html").read_bytes()
    rehash(d, "figures/figure1_xy.png")
    code, _, err = run_cli(["report", str(d)], capsys)
    # (its summary, a fake's, names no inputs: the page leaves out its command, which is another note)
    assert code == 0 and "figure1_xy.png" not in err and b"figures/figure1_xy.png" in (d / "report.html").read_bytes()


@pytest.mark.physics  # a real 0.2 s run: plot and render draw from it as mjtrack wrote it, and refuse it edited
def test_plot_and_render_draw_a_real_run_as_written_and_refuse_its_edited_log(tmp_path, capsys):
    d = tmp_path / "run"
    code, _, err = run_cli(["run", str(SCENARIOS / "hovercraft_unicycle.toml"), "--out", str(d), "--set",
                            "duration=0.2", "--quiet"], capsys)
    assert code == 0, err
    code, out, err = run_cli(["plot", str(d)], capsys)
    assert code == 0 and "figure1_xy.png" in out, err
    lines = (d / "log.csv").read_text().splitlines()
    (d / "log.csv").write_text("\n".join(lines[:-1]) + "\n")  # the last row dropped: a plausible log, not mjtrack's
    before = snapshot(d)
    for command, extra in (("plot", []), ("render", ["--video", str(tmp_path / "v.gif"), "--size", "32x24"])):
        code, _, err = run_cli([command, str(d), *extra], capsys)
        assert code == 2 and "log.csv: was changed after mjtrack wrote it" in err, err
    assert snapshot(d) == before and not (tmp_path / "v.gif").exists()


@pytest.mark.physics
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(scenario=st.sampled_from(["hovercraft_unicycle", "quadrotor_helix"]),
       big=st.sampled_from([1e308, -1e200, 3e16, 1e15 * 1.0000001]))
def test_a_start_past_what_a_figure_draws_is_a_diverged_run_with_its_figures(tmp_path_factory, capsys, scenario, big):
    # found writing the test below: a start of 1e14 m (or 1e308) diverges at once, and its Figure 1 was
    # matplotlib's "arange: cannot compute length" traceback after the run, nothing kept
    n = 2 if scenario.startswith("hover") else 3
    out = tmp_path_factory.mktemp("big") / "o"
    code, _, err = run_cli(["run", scenario, "--out", str(out), "--set", "duration=0.05", "--set",
                            f"initial.position={json.dumps([big, big, 0.0][:n])}", "--quiet"], capsys)
    assert code == 1 and "Traceback" not in err, err
    assert json.loads((out / "summary.json").read_text())["status"] == "diverged"
    from mjtrack.outputs.figures import FIGURES

    assert {name for name, _ in FIGURES[n]} <= {p.name for p in (out / "figures").iterdir()}


def test_a_figure_draws_a_value_past_its_limit_as_missing():
    from mjtrack.outputs import figures

    log = figures.Log(["t", "x"], np.array([[0.0, 1e15], [0.1, -1e15], [0.2, 1.0000001e15], [0.3, np.inf], [0.4, 2.0]]))
    np.testing.assert_array_equal(log["x"], [1e15, -1e15, np.nan, np.nan, 2.0])


# --- pass 16: a library's warning is never a line of mjtrack's --------------------------------------------------

HUGE = st.sampled_from([1e308, -1e308, 1.7e308])


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(big=HUGE, at=st.lists(st.integers(0, 3), min_size=2, max_size=4, unique=True))
def test_a_quaternion_whose_norm_overflows_is_one_line_with_no_librarys_warning(tmp_path_factory, capsys, big, at):
    # its norm overflows in numpy, which warns; the check refuses it on the next line
    vec = [big if i in at else 0.0 for i in range(4)]
    out = tmp_path_factory.mktemp("w") / "o"
    with warnings.catch_warnings():  # pytest records warnings: here each one is written to stderr, as Python does
        warnings.simplefilter("always")
        warnings.showwarning = lambda m, c, f, n, file=None, line=None: sys.stderr.write(
            warnings.formatwarning(m, c, f, n, line))
        code, _, err = run_cli(["run", "quadrotor_helix", "--out", str(out), "--set", "duration=0.05", "--set",
                                f"initial.quaternion={json.dumps(vec)}"], capsys)
    assert code == 2 and err.strip().splitlines() == [
        "mjtrack: error: initial.quaternion: must be a unit quaternion [w, x, y, z], norm is inf"], err
    assert not out.exists()


def test_the_command_line_shows_no_librarys_warning(tmp_path):
    # as a user runs it: a process of its own, Python's default filters
    out = tmp_path / "o"
    proc = subprocess.run([sys.executable, "-m", "mjtrack", "run", "quadrotor_helix", "--out", str(out), "--set",
                           "duration=0.05", "--set", "initial.quaternion=[1e308,1e308,0,0]"], capture_output=True,
                          text=True, timeout=300, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 2 and proc.stderr.splitlines() == [
        "mjtrack: error: initial.quaternion: must be a unit quaternion [w, x, y, z], norm is inf"], proc.stderr
    assert not out.exists()
