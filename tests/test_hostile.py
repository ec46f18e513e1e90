"""Hostile inputs, part two: campaigns, resumes, paths and user code that try to fake, hang or mix results.

Each test names the failure it was written against (issue 20); each failed on the code before its fix.
"""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import ROOT, run_cli

DATA = ROOT / "tests" / "data"
ENV = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{DATA}"}

CAMPAIGN = """
name = "h"
scenario = "hovercraft_unicycle"
samples = {samples}
seed = 3
{top}
[set]
duration = {duration}

[vary]
"initial.yaw" = {{ uniform = [-1.0, 1.0] }}
{extra}
"""


def _campaign(tmp_path, samples=2, duration=0.2, top="", extra="", scenario=None, name="c.toml") -> Path:
    text = CAMPAIGN.format(samples=samples, duration=duration, top=top, extra=extra)
    if scenario is not None:
        text = text.replace('scenario = "hovercraft_unicycle"', f'scenario = "{scenario}"')
    p = tmp_path / name
    p.write_text(text)
    return p


def _rows(d: Path) -> list[dict]:
    with open(d / "runs.csv", newline="") as f:
        return list(csv.DictReader(f))


def _user_scenario(tmp_path, target: str, name="user.toml") -> Path:
    """hovercraft_unicycle_lookahead under the user controller ``ctl_example:<target>``."""
    text = (ROOT / "scenarios" / "hovercraft_unicycle_lookahead.toml").read_text()
    head, rest = text.split("[controller]", 1)
    f = tmp_path / name
    f.write_text(head + f'[controller]\ntype = "python"\ntarget = "ctl_example:{target}"\n\n'
                 + rest[rest.index("[reference]"):])
    return f


@pytest.fixture
def user_module(monkeypatch):
    monkeypatch.syspath_prepend(str(DATA))


def _one_line_exit_2(code, err, needle):
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert needle in err, err


# --- wall-time limits ------------------------------------------------------------------------------


@pytest.mark.physics
def test_a_timeout_shorter_than_one_segment_of_the_loop_fires(tmp_path, capsys):
    # A 0.2 s run is one segment of the compiled loop, which checked the limit only between segments:
    # timeout_s = 1e-6 gave "ok" rows. The mutant without the check after the loop fails here.
    f = _campaign(tmp_path, top="timeout_s = 1e-6")
    code, _, err = run_cli(["campaign", str(f), "--out", str(tmp_path / "c"), "--quiet", "--workers", "1"], capsys)
    assert code == 0, err
    assert [r["status"] for r in _rows(tmp_path / "c")] == ["timeout", "timeout"]


@pytest.mark.physics
def test_timeout_s_stops_a_controller_that_blocks_in_compute(tmp_path, capsys, user_module):
    # ctl_example.Blocks sleeps ten minutes in its first compute. The sample must end at its limit
    # (1 s), not at the executor's hard limit (30 s later) nor never; warm-up must not call it at all.
    user = _user_scenario(tmp_path, "Blocks")
    f = _campaign(tmp_path, samples=1, duration=1.0, top="timeout_s = 1.0", scenario=user.name)
    t0 = time.monotonic()
    code, _, err = run_cli(["campaign", str(f), "--out", str(tmp_path / "c"), "--quiet", "--workers", "1"], capsys)
    took = time.monotonic() - t0
    rows = _rows(tmp_path / "c")
    assert code == 0 and [r["status"] for r in rows] == ["timeout"], (err, rows)
    assert took < 25, took  # the hard limit would be 31 s; the controller's sleep 600 s


# --- campaign files --------------------------------------------------------------------------------


def test_a_grid_value_of_the_wrong_type_is_the_files_error(tmp_path, capsys):
    # It was a column of "invalid" rows, after running the rest.
    f = _campaign(tmp_path, extra='[grid]\n"controller.ke" = [0.5, "fast"]\n')
    code, _, err = run_cli(["campaign", str(f), "--out", str(tmp_path / "c"), "--quiet"], capsys)
    _one_line_exit_2(code, err, 'grid."controller.ke"[1]')
    assert not (tmp_path / "c").exists()


def test_sample_refuses_the_options_it_would_ignore(tmp_path, capsys):
    # --sample silently ignored --resume (and --keep-logs, --quiet's sibling options).
    f = _campaign(tmp_path)
    for opt in ("--resume", "--keep-logs"):
        code, _, err = run_cli(["campaign", str(f), "--sample", "0", "--out", str(tmp_path / "s"), opt], capsys)
        _one_line_exit_2(code, err, opt)
    assert not (tmp_path / "s").exists()


# --- paths -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("args", [
    ["run", "hovercraft_unicycle", "--out", "a" * 300],
    ["run", "hovercraft_unicycle", "--out", "b" * 240],  # legal alone; its temporary's name is not
    ["run", "hovercraft_unicycle", "--out", "o", "--video", "v" * 236 + ".gif"],
    ["run", "hovercraft_unicycle", "--out", "d/" * 2100 + "x"],
    ["campaign", "hover_global", "--out", "c" * 240],
], ids=["300", "240", "video-240", "path-4200", "campaign-240"])
def test_a_name_too_long_for_the_filesystem_is_refused_before_simulating(tmp_path, monkeypatch, capsys, args):
    # Each crashed with a traceback: at the first stat (300), or after simulating, when the temporary's
    # name passed 255 bytes (240: the run was lost).
    monkeypatch.chdir(tmp_path)
    from mjtrack import runner

    monkeypatch.setattr(runner, "run", lambda *a, **k: pytest.fail("simulated"))
    code, _, err = run_cli(args, capsys)
    _one_line_exit_2(code, err, "refusing")
    assert os.listdir(tmp_path) == []


def test_a_name_that_fits_with_its_temporary_is_accepted(tmp_path, monkeypatch, capsys):
    # The limit is exact: 233 bytes and the 22 of ".<name>.mjtrack-tmp.XXXXXXXX" make 255.
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", "n" * 233, "--set", "duration=0.05",
                            "--no-figures"], capsys)
    assert code == 0, err
    assert os.listdir(tmp_path) == ["n" * 233]


def test_the_loser_of_two_new_campaigns_on_one_out_leaves_nothing(tmp_path, monkeypatch, capsys):
    # It exited 3 and left an empty .kept-PID directory. The race is made certain here: the other
    # campaign's directory appears just before this one publishes its start.
    from mjtrack.outputs import rundir

    real = rundir.rename_noreplace
    out = tmp_path / "c"

    def other_wins(src, dst):
        if Path(dst) == out and not out.exists():
            out.mkdir()
            (out / "theirs").write_text("the winner's")
        return real(src, dst)

    monkeypatch.setattr(rundir, "rename_noreplace", other_wins)
    f = _campaign(tmp_path)
    code, _, err = run_cli(["campaign", str(f), "--out", str(out), "--quiet"], capsys)
    _one_line_exit_2(code, err, "appeared")
    assert sorted(os.listdir(tmp_path)) == ["c", "c.toml"] and os.listdir(out) == ["theirs"]


def test_an_mjcf_include_over_2_gb_is_one_line_and_writes_no_mujoco_log(tmp_path, monkeypatch, capsys):
    # MuJoCo's warning ("File size over 2GB") went to ./MUJOCO_LOG.TXT on this exit-2 path.
    monkeypatch.chdir(tmp_path)
    with open(tmp_path / "big.xml", "wb") as f:
        f.truncate(2200 << 20)  # sparse: no disk used
    (tmp_path / "inc.xml").write_text('<mujoco><include file="big.xml"/></mujoco>')
    code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", "o", "--set", f'vehicle="{tmp_path}/inc.xml"'],
                           capsys)
    _one_line_exit_2(code, err, "over 2GB")
    assert sorted(os.listdir(tmp_path)) == ["big.xml", "inc.xml"]
