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

from conftest import ROOT, rehash, run_cli

from mjtrack.studies.campaign import lock_holder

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


def test_a_bad_video_size_is_refused_before_the_scenario_is_built(tmp_path, capsys, monkeypatch):
    # 0x0 and 100000x100000 were refused only after the build, which compiles the law (67 s on a cold cache).
    from mjtrack.inputs import scenario

    monkeypatch.setattr(scenario, "build", lambda *a, **k: pytest.fail("built"))
    for size in ("0x0", "100000x100000"):
        code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", str(tmp_path / "o"), "--video",
                                str(tmp_path / "v.mp4"), "--size", size], capsys)
        _one_line_exit_2(code, err, "--size")
    assert os.listdir(tmp_path) == []


# --- a user's controller that kills its own process ------------------------------------------------


def _mjtrack(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "mjtrack", *map(str, args)], env=ENV, capture_output=True,
                          text=True, timeout=timeout)


@pytest.mark.physics
@pytest.mark.parametrize("kind, how", [("segfault", "killed by SIGSEGV"), ("exit", "exit code 7")])
def test_a_controller_that_kills_its_process_ends_the_run_in_error(tmp_path, kind, how):
    # It exited 139 (or 7) with no message and nothing written: the controller's crash was mjtrack's. Run
    # in a subprocess, so that a regression fails this test instead of crashing pytest.
    user = _user_scenario(tmp_path, "Crashes")
    out = tmp_path / "o"
    got = _mjtrack("run", user, "--out", out, "--set", "duration=2.0", "--set", f'controller.params.kind="{kind}"',
                   "--no-figures")
    err = got.stderr.strip()
    assert got.returncode == 1 and len(err.splitlines()) == 1 and "Traceback" not in err, (got.returncode, err)
    assert f"the controller Crashes's process ended at t = 0.500 s ({how})" in err, err
    summary = json.loads((out / "summary.json").read_text())
    # the log is the parent's, kept to the control step at the crash: its row logs the state the child was sent
    assert summary["status"] == "error" and summary["final"]["time"] == pytest.approx(0.5)


@pytest.mark.physics
def test_a_controller_that_crashes_is_an_error_row_and_the_campaign_goes_on(tmp_path, capsys, user_module):
    user = _user_scenario(tmp_path, "Crashes")
    f = _campaign(tmp_path, samples=3, duration=1.0, scenario=user.name)
    code, _, err = run_cli(["campaign", str(f), "--out", str(tmp_path / "c"), "--quiet", "--workers", "2"], capsys)
    rows = _rows(tmp_path / "c")
    assert code == 0 and [r["status"] for r in rows] == ["error"] * 3, (err, rows)
    assert all("killed by SIGSEGV" in r["message"] for r in rows), rows


@pytest.mark.physics
def test_timeout_s_stops_a_controller_that_blocks_every_signal(tmp_path, capsys, user_module):
    # Blocked in C with every signal masked, it held its sample to the executor's hard limit (31 s) in the
    # runner's process; in its own, the parent's alarm kills it at the 1 s limit.
    user = _user_scenario(tmp_path, "Crashes")
    f = _campaign(tmp_path, samples=1, duration=1.0, top="timeout_s = 1.0", scenario=user.name,
                  extra='"controller.params.kind" = { choice = ["hang"] }')
    t0 = time.monotonic()
    code, _, err = run_cli(["campaign", str(f), "--out", str(tmp_path / "c"), "--quiet", "--workers", "1"], capsys)
    took = time.monotonic() - t0
    rows = _rows(tmp_path / "c")
    assert code == 0 and [r["status"] for r in rows] == ["timeout"], (err, rows)
    assert took < 25, took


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
    from mjtrack.sim import runner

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


# --- resume trusts only what it can check ----------------------------------------------------------


def _rewrite_row(d: Path, k: int, edit, fix_checksum: bool) -> None:
    """Row k of d/runs.csv changed by ``edit(dict)``; its checksum recomputed if ``fix_checksum``."""
    from mjtrack.studies.campaign.store import CHECKSUM, checksum

    with open(d / "runs.csv", newline="") as f:
        lines = list(csv.reader(f))
    header, rows = lines[0], lines[1:]
    row = dict(zip(header, rows[k]))
    extra = edit(row)
    cells = [row[h] for h in header]
    if fix_checksum:
        cells[header.index(CHECKSUM)] = checksum(cells, header)
    rows[k] = cells
    rows += extra or []
    with open(d / "runs.csv", "w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows([header, *rows])


def _metric_cut(row):
    row["max_abs_u1"] = row["max_abs_u1"][:5]


def _bogus_status(row):
    row["status"] = "bogus"


def _sample(value):
    def edit(row):
        row["sample"] = value
    return edit


def _other_seed(row):
    row["seed"] = str(int(row["seed"]) + 1)


def _conflicting_copy(row):
    copy = dict(row, final_position_error_m="0.0")
    from mjtrack.studies.campaign.store import checksum

    header = list(row)
    cells = [copy[h] for h in header]
    cells[header.index("row_crc32")] = checksum(cells, header)
    return [cells]


def _beyond_the_last(row):
    """A copy of the row as sample 3 of 3 would be drawn, self-consistent and "invalid" (a status without a
    trace, so no missing record gives it away): only the range check sees it."""
    from mjtrack.studies.campaign import load
    from mjtrack.studies.campaign.store import cells, checksum
    from mjtrack.studies.campaign.worker import _head

    camp = load(Path(os.environ["MJTRACK_TEST_CAMPAIGN"]))
    header = list(row)
    c = cells({**row, **_head(camp, 3)[1], "status": "invalid"}, camp, header)
    c[header.index("row_crc32")] = checksum(c, header)
    return [c]


DAMAGE = [  # (edit, recompute the checksum?): the checksum alone, and each check without it
    (_metric_cut, False), (_bogus_status, True), (_sample("99"), True), (_sample("-1"), True),
    (_sample("abc"), True), (_other_seed, True), (_conflicting_copy, True), (_beyond_the_last, True),
]


@pytest.mark.physics
@pytest.mark.parametrize("edit, fix", DAMAGE, ids=[f"{e.__name__}{'+crc' if f else ''}" for e, f in DAMAGE])
def test_resume_reruns_a_row_it_cannot_trust(tmp_path, capsys, monkeypatch, edit, fix):
    # Resume trusted any row with the right number of cells: a metric cut short, status "bogus", a
    # conflicting duplicate (the last won), samples 99 and -1 ("8 of 6 runs"), a sample "abc" (a traceback).
    f = _campaign(tmp_path, samples=3)
    monkeypatch.setenv("MJTRACK_TEST_CAMPAIGN", str(f))
    whole, part = tmp_path / "whole", tmp_path / "part"
    for d in (whole, part):
        assert run_cli(["campaign", str(f), "--out", str(d), "--quiet"], capsys)[0] == 0
    _rewrite_row(part, 1, edit, fix)
    code, _, err = run_cli(["campaign", str(f), "--out", str(part), "--resume", "--quiet"], capsys)
    assert code == 0, err
    assert "dropped" in err and len(err.strip().splitlines()) == 1, err
    strip = [{k: v for k, v in r.items() if k != "wall_time_s"} for r in _rows(part)]
    assert strip == [{k: v for k, v in r.items() if k != "wall_time_s"} for r in _rows(whole)]
    assert json.loads((part / "campaign.json").read_text())["completed"] == 3


@pytest.mark.physics
def test_resume_drops_damaged_trace_records_and_reruns_their_samples(tmp_path, capsys):
    # Random bytes in traces.bin gave a corrupt traces.npz: its records were taken as they came.
    import numpy as np

    f = _campaign(tmp_path, samples=3)
    whole, part = tmp_path / "whole", tmp_path / "part"
    for d in (whole, part):
        assert run_cli(["campaign", str(f), "--out", str(d), "--quiet"], capsys)[0] == 0
    raw = bytearray((part / "traces.bin").read_bytes())
    raw[len(raw) // 2: len(raw) // 2 + 64] = os.urandom(64)  # inside the second record
    (part / "traces.bin").write_bytes(bytes(raw) + os.urandom(1000))
    code, _, err = run_cli(["campaign", str(f), "--out", str(part), "--resume", "--quiet"], capsys)
    assert code == 0 and "trace records whose checksum fails" in err, err
    a, b = np.load(part / "traces.npz"), np.load(whole / "traces.npz")
    assert all(np.array_equal(a[k], b[k], equal_nan=True) for k in ("sample", "t", "e", "V3"))


def test_resume_without_runs_csv_is_one_line(tmp_path, capsys):
    f = _campaign(tmp_path, samples=1, duration=0.05)
    assert run_cli(["campaign", str(f), "--out", str(tmp_path / "c"), "--quiet"], capsys)[0] == 0
    (tmp_path / "c" / "runs.csv").unlink()
    code, _, err = run_cli(["campaign", str(f), "--out", str(tmp_path / "c"), "--resume", "--quiet"], capsys)
    _one_line_exit_2(code, err, "runs.csv")
    assert lock_holder(tmp_path / "c") is None


@pytest.mark.parametrize("command", ["campaign", "falsify"])
def test_resume_of_a_directory_that_does_not_exist_is_refused(tmp_path, capsys, command):
    # --resume on a missing directory silently started every sample, as if --resume were not there.
    f = _campaign(tmp_path, samples=1, duration=0.05) if command == "campaign" else \
        ROOT / "campaigns" / "hover_falsify_sampling.toml"
    code, _, err = run_cli([command, str(f), "--out", str(tmp_path / "nowhere"), "--resume", "--quiet"], capsys)
    _one_line_exit_2(code, err, "does not exist, so there is nothing to resume")
    assert not (tmp_path / "nowhere").exists()


def test_plot_of_a_campaign_with_a_corrupt_traces_npz_is_one_line(tmp_path, capsys):
    f = _campaign(tmp_path, samples=1, duration=0.05)
    assert run_cli(["campaign", str(f), "--out", str(tmp_path / "c"), "--quiet"], capsys)[0] == 0
    (tmp_path / "c" / "traces.npz").write_bytes(os.urandom(500))
    rehash(tmp_path / "c", "traces.npz")  # vouched for, as a user can: else plot refuses it as edited, first
    code, _, err = run_cli(["plot", str(tmp_path / "c")], capsys)
    _one_line_exit_2(code, err, "traces.npz is damaged")


# --- --force deletes only what mjtrack wrote --------------------------------------------------------


def _short_run(out: Path, capsys, *extra) -> None:
    code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", str(out), "--set", "duration=0.05", *extra],
                           capsys)
    assert code == 0, err


@pytest.mark.physics
@pytest.mark.parametrize("kind", ["run", "campaign"])
def test_force_refuses_a_marked_directory_holding_a_users_file(tmp_path, capsys, kind):
    # --force deleted user files placed inside a marked directory along with mjtrack's own.
    out = tmp_path / "o"
    if kind == "run":
        _short_run(out, capsys)
        again = ["run", "hovercraft_unicycle", "--out", str(out), "--set", "duration=0.05", "--force"]
    else:
        f = _campaign(tmp_path, samples=1, duration=0.05)
        assert run_cli(["campaign", str(f), "--out", str(out), "--quiet", "--keep-logs"], capsys)[0] == 0
        again = ["campaign", str(f), "--out", str(out), "--quiet", "--force"]
    notes = out / "figures" / "my-notes.txt"
    notes.write_text("mine")
    code, _, err = run_cli(again, capsys)
    _one_line_exit_2(code, err, "my-notes.txt")
    assert notes.read_text() == "mine"
    notes.unlink()  # without it, --force replaces the directory
    assert run_cli(again, capsys)[0] == 0 and not notes.exists()


def test_force_refuses_a_hand_written_mark(tmp_path, capsys):
    # Any directory with a hand-written .mjtrack-run was replaced, whatever it held.
    out = tmp_path / "o"
    out.mkdir()
    (out / ".mjtrack-run").write_text('{"mjtrack": "run"}')
    (out / "thesis.tex").write_text("years of work")
    code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", str(out), "--force"], capsys)
    _one_line_exit_2(code, err, "lists none of the files")
    assert (out / "thesis.tex").read_text() == "years of work"


def test_force_replaces_what_mjtrack_added_later(tmp_path, capsys):
    # Figures drawn by `mjtrack plot` into a --no-figures run count as mjtrack's: the mark lists them.
    out = tmp_path / "o"
    _short_run(out, capsys, "--no-figures")
    assert run_cli(["plot", str(out)], capsys)[0] == 0
    from mjtrack.outputs import rundir

    assert rundir.foreign(out) is None
    _short_run(out, capsys, "--force")


def test_a_mark_lists_what_is_in_its_directory(tmp_path, capsys):
    from mjtrack.outputs import rundir

    out = tmp_path / "o"
    _short_run(out, capsys)
    files = json.loads((out / rundir.RUN_MARK).read_text())["files"]
    assert {"log.csv", "summary.json", "scenario.toml", "figures"} <= set(files)
    assert rundir.foreign(out) is None
    (out / "x").mkdir()
    assert rundir.foreign(out) == out / "x"


# --- a campaign's identity covers every input of its rows ------------------------------------------


@pytest.mark.physics
def test_resume_refuses_when_the_vehicles_mjcf_changed(tmp_path, capsys):
    # --resume after the MJCF's mass went 5.5 -> 8.0 ran and mixed rows of both models.
    for name in ("hovercraft.xml",):
        (tmp_path / name).write_text((ROOT / "models" / name).read_text())
    f = _campaign(tmp_path, samples=2, duration=0.05, extra="")
    f.write_text(f.read_text().replace("[set]\n", f'[set]\nvehicle = "{tmp_path / "hovercraft.xml"}"\n'))
    out = tmp_path / "c"
    assert run_cli(["campaign", str(f), "--out", str(out), "--quiet"], capsys)[0] == 0
    xml = tmp_path / "hovercraft.xml"
    text = xml.read_text()
    assert 'mass="5.5"' in text
    xml.write_text(text.replace('mass="5.5"', 'mass="8.0"'))
    code, _, err = run_cli(["campaign", str(f), "--out", str(out), "--resume", "--quiet"], capsys)
    _one_line_exit_2(code, err, f"vehicle file {xml} changed")
    xml.write_text(text)  # the same inputs again: resume goes on
    assert run_cli(["campaign", str(f), "--out", str(out), "--resume", "--quiet"], capsys)[0] == 0


def test_a_campaigns_inputs_cover_sources_versions_mjcf_and_a_users_module(tmp_path, user_module):
    from mjtrack.inputs import scenario
    from mjtrack.inputs.provenance import inputs

    setup = scenario.build(scenario.load(_user_scenario(tmp_path, "Constant")))
    got = inputs(setup)
    assert {"mjtrack sources", "mujoco", "numpy"} <= set(got)
    assert any(k.startswith("vehicle file ") and k.endswith("hovercraft.xml") for k in got)
    assert any(k.startswith("controller module ") and k.endswith("ctl_example.py") for k in got)


# --- interrupts ------------------------------------------------------------------------------------


def _children(pid: int) -> list[int]:
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            if int(stat.read_text().rsplit(")", 1)[1].split()[1]) == pid:
                kids.append(int(stat.parent.name))
        except (OSError, IndexError, ValueError):
            continue
    return kids


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.physics
@pytest.mark.parametrize("gap", [0.0, 0.01, 0.05])
def test_two_interrupts_in_quick_succession_end_the_campaign(tmp_path, gap):
    # Two SIGINTs within about 50 ms hung the campaign forever after its "interrupted" line: the second
    # cut the loop that stops the workers short, and the one left alive hung the interpreter's exit.
    f = _campaign(tmp_path, samples=4, duration=400.0)
    out = tmp_path / "c"
    proc = subprocess.Popen([sys.executable, "-m", "mjtrack", "campaign", str(f), "--out", str(out), "--quiet",
                             "--workers", "2"], cwd=tmp_path, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 300
    workers = []
    while time.monotonic() < deadline and proc.poll() is None and len(workers) < 2:
        if lock_holder(out) is not None:
            workers = _children(proc.pid)
        time.sleep(0.05)
    assert len(workers) >= 2, proc.communicate()[1]
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    time.sleep(gap)
    proc.send_signal(signal.SIGINT)
    try:
        code = proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("the campaign hung after two interrupts")
    assert code == 130, proc.stderr.read()
    time.sleep(0.5)
    assert not [w for w in workers if _alive(w)]
    assert lock_holder(out) is None


def test_an_action_of_the_wrong_shape_is_refused(tmp_path):
    # TrackingEnv broadcast a scalar (or a longer vector) over the actuators.
    from mjtrack.envs import TrackingEnv  # gymnasium is in the dev extra: CI has it

    env = TrackingEnv("hovercraft_unicycle")
    env.reset(seed=0)
    for bad in (0.5, [0.1, 0.2, 0.3], [[0.1, 0.2]]):
        with pytest.raises(ValueError, match="shape"):
            env.step(bad)
    env.step(env.action_space.sample())


# --- a divergence names its cause by experiment ----------------------------------------------------


@pytest.mark.physics
@pytest.mark.parametrize("overrides, cause, rerun, words, until", [
    # At 10 Hz the paper's hovercraft loop (fastest rate 42 /s, rate x period 4.2) blows up on MuJoCo at
    # t = 2.0 s; the same law in continuous time from the same start stays bounded over those 2.2 s.
    (["duration=30", "controller.rate=10"], "sampled loop", "ok", "the sampled loop diverged", (2.0, 3.5)),
    # A limit the start already breaks fails in continuous time too: the law (with its limits), not sampling.
    (["duration=5", "limits.max_position_error=0.5"], "the law", "diverged", "the law itself fails here", (0, 0.2)),
], ids=["sampling", "law"])
def test_a_divergence_is_named_by_a_continuous_rerun(tmp_path, capsys, overrides, cause, rerun, words, until):
    sets = [a for o in overrides for a in ("--set", o)]
    code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", str(tmp_path / "o"), *sets, "--no-figures"],
                           capsys)
    got = json.loads((tmp_path / "o" / "summary.json").read_text())["divergence_cause"]
    assert code == 1 and got["cause"] == cause and got["rerun_status"] == rerun, got
    assert until[0] < got["rerun_until_s"] < until[1]  # up to the divergence and a tenth more, not the duration
    assert words in err


def test_an_ok_run_has_no_divergence_cause(tmp_path, capsys):
    assert run_cli(["run", "hovercraft_unicycle", "--out", str(tmp_path / "o"), "--set", "duration=0.05",
                    "--no-figures"], capsys)[0] == 0
    assert "divergence_cause" not in json.loads((tmp_path / "o" / "summary.json").read_text())


def test_a_stiff_loop_at_the_papers_weights_gets_the_weights_hint(tmp_path, capsys, monkeypatch):
    # The warning suggested a 0.15 ms step only; the weights are what make the quadrotor stiff (N11).
    from mjtrack.sim import runner

    monkeypatch.setattr(runner, "run", lambda *a, **k: pytest.fail("simulated"))
    code, _, err = run_cli(["run", "quadrotor_setpoint_inverted", "--out", str(tmp_path / "o"), "--strict",
                            "--set", "controller.phi_weight=1.0", "--set", "controller.z2_weight=1.0"], capsys)
    assert code == 2 and "paper-notes N11" in err and "controller.phi_weight = 1372" in err, err
    from conftest import build
    from mjtrack.verdict.analysis import continuous_estimate, weights_hint

    setup = build("quadrotor_setpoint_inverted", "controller.phi_weight=1.0", "controller.z2_weight=1.0")
    est = continuous_estimate(setup)
    hint = weights_hint(setup, est)
    # the suggested weights' own estimate, recomputed: 46 /s against 3.4e3 /s at b = c = 1
    assert hint["fastest_rate_per_s"] < 0.05 * est["fastest_rate_per_s"]
    assert weights_hint(build("quadrotor_setpoint_inverted"), est) is None  # the shipped weights: no hint


def _small_auv(tmp_path) -> Path:
    """A REMUS-100-sized AUV (25.5 kg, roll inertia 0.092 kg m^2) on a 5 m helix at a 0.5 ms step, with gains
    synthesized for epsilon = 0.1 m: the issue's user vehicle, made from models/auv.xml."""
    xml = (ROOT / "models" / "auv.xml").read_text()
    for old, new in (('mass="6600.863156310585" diaginertia="2112.804279071892 6548.5843201126045 6125.601009056223"',
                      'mass="25.5" diaginertia="0.09206 3.3091 3.3091"'),
                     ('size="2.0 0.8 0.98" material="hull"', 'size="0.8 0.095 0.095" material="hull"'),
                     ('pos="0 0 0.15" gravcomp="6.56802304110506e+19"', 'pos="0 0 0.01" gravcomp="2.5627e+17"'),
                     ('ctrlrange="-5000 5000"', 'ctrlrange="-500 500"'),
                     ('ctrlrange="-20000 20000"', 'ctrlrange="-2000 2000"')):
        assert old in xml
        xml = xml.replace(old, new)
    (tmp_path / "small_auv.xml").write_text(xml)
    toml = (ROOT / "scenarios" / "auv_helix.toml").read_text()
    for old, new in (('vehicle = "auv"', 'vehicle = "small_auv.xml"\nvehicle_type = "auv"'),
                     ("timestep = 0.005", "timestep = 0.0005"), ("radius = 20.0", "radius = 5.0"),
                     ("position = [15.0, 5.0, 0.0]", "position = [4.0, 1.0, 0.0]"),
                     ("z2_weight = 6600.0", "z2_weight = 25.5"), ("epsilon = 2.0", "epsilon = 0.1"),
                     ("duration = 400.0", "duration = 1.0")):
        assert old in toml
        toml = toml.replace(old, new)
    (tmp_path / "small_auv.toml").write_text(toml)
    return tmp_path / "small_auv.toml"


def test_the_sampling_estimate_linearises_the_form_that_runs(tmp_path):
    # Section 3's form stood in for Section 5's (whose |v| v has a kink at rest) and said 0.32 for both; the
    # loop that runs is four times faster along its first periods, and it is the one that blows up (below).
    from mjtrack.inputs import scenario
    from mjtrack.verdict.analysis import FLOW_PERIODS, continuous_estimate

    f = _small_auv(tmp_path)
    s5 = continuous_estimate(scenario.build(scenario.load(f)))
    s3 = continuous_estimate(scenario.build(scenario.load(f, ['controller.h_form="section3"'])))
    assert s5["at_s"] == pytest.approx([(k + 1) * 5e-4 for k in range(FLOW_PERIODS)]) and s3["at_s"] == [0.0]
    # 2000 /s against 645 /s; the limit 0.5 lies between them with a margin of 1.5x either way.
    assert s5["rate_times_period"] > 0.75 and s3["rate_times_period"] < 0.35, (s5, s3)


@pytest.mark.physics
def test_the_form_the_estimate_warns_about_is_the_one_that_blows_up(tmp_path, capsys):
    f = _small_auv(tmp_path)
    code, _, err = run_cli(["run", str(f), "--out", str(tmp_path / "s5"), "--no-figures"], capsys)
    # the one-step map (issue 42) sees the hold's mode at t = 0.48 s, 960 periods in: even one physics step is too long
    assert code == 1 and "warning: the sampled loop's one-step map" in err and "shorten physics.timestep" in err, err
    got = json.loads((tmp_path / "s5" / "summary.json").read_text())
    # MuJoCo resets the state at 0.56 s; the continuous rerun stays bounded, so the log's guess that Assumption
    # 2 drove it (B near-singular by then) gives way to the experiment's verdict.
    assert got["divergence_cause"]["cause"] == "sampled loop" and "Assumption 2 failing" not in got["message"], got
    code, _, err = run_cli(["run", str(f), "--out", str(tmp_path / "s3"), "--no-figures",
                            "--set", 'controller.h_form="section3"'], capsys)
    assert code == 0 and "warning" not in err, err


# --- a full disk -----------------------------------------------------------------------------------


def _enospc(*a, **k):
    import errno

    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_a_full_disk_while_writing_a_run_is_one_line(tmp_path, monkeypatch, capsys):
    # It crashed with a traceback (the temporary was cleaned).
    from mjtrack.outputs import summary

    monkeypatch.setattr(summary, "write_log", _enospc)
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", "o", "--set", "duration=0.05"], capsys)
    assert code == 3 and len(err.strip().splitlines()) == 1 and "No space left" in err, err
    assert os.listdir(tmp_path) == []


@pytest.mark.physics
def test_a_full_disk_during_a_campaign_is_one_line_and_resumable(tmp_path, monkeypatch, capsys):
    # It crashed with a traceback and left its lock (and an empty figures/).
    from mjtrack.studies.campaign.store import Store

    real, calls = Store.append, []

    def fills(self, out):
        calls.append(out.sample)
        if len(calls) == 2:
            _enospc()
        return real(self, out)

    monkeypatch.setattr(Store, "append", fills)
    f = _campaign(tmp_path, samples=3, duration=0.05)
    out = tmp_path / "c"
    code, _, err = run_cli(["campaign", str(f), "--out", str(out), "--quiet", "--workers", "1"], capsys)
    assert code == 3 and len(err.strip().splitlines()) == 1 and "--resume" in err, err
    assert lock_holder(out) is None and len(_rows(out)) == 1
    monkeypatch.setattr(Store, "append", real)
    assert run_cli(["campaign", str(f), "--out", str(out), "--quiet", "--resume"], capsys)[0] == 0
    assert len(_rows(out)) == 3
