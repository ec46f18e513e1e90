"""Campaigns: the file's validation, reproducible draws, one table for any backend, nothing lost."""

import contextlib
import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjtrack.verdict import theorem1
from mjtrack.studies.campaign import load, lock_holder
from mjtrack.studies.campaign.sample import draws
from mjtrack.studies.campaign.store import fmt
from mjtrack.support.geometry import euler_to_rot

from conftest import ROOT, run_cli

SMALL = """
name = "small"
description = "short hovercraft runs"
scenario = "hovercraft_unicycle"
samples = {samples}
seed = 11

[set]
duration = {duration}

[vary]
"initial.position" = {{ uniform = [[-2.0, -2.0], [2.0, 2.0]] }}
"initial.yaw" = {{ uniform = [-3.141592653589793, 3.141592653589793] }}
"controller.ke" = {{ choice = [0.4, 0.8] }}
{extra}
[grid]
"controller.rate" = [1000.0, 100.0]
"""
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _file(tmp_path, samples=3, duration=2.0, extra="", name="c.toml") -> Path:
    p = tmp_path / name
    p.write_text(SMALL.format(samples=samples, duration=duration, extra=extra))
    return p


def _table(d: Path) -> list[dict]:
    """runs.csv without wall_time_s, the one column that is measured rather than computed."""
    with open(d / "runs.csv", newline="") as f:
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(f)]


def _text_without_wall_time(d: Path) -> str:
    lines = (d / "runs.csv").read_text().splitlines()
    return "\n".join(line.rsplit(",", 1)[0] for line in lines)


# --- the file ------------------------------------------------------------------------------------

BAD = [
    ("frobnicate = 1\n", "frobnicate"),
    ('[vary]\n"initial.yaw" = { triangular = [0.0, 1.0] }\n', 'vary."initial.yaw".triangular'),
    ('[vary]\n"initial.yaw" = { uniform = [1.0, 0.0] }\n', "low 1.0 > high 0.0"),
    ('[vary]\n"initial.position" = { uniform = [[0.0], [1.0]] }\n', "two lists of 2 numbers"),
    ('[vary]\n"initial.yaw" = { uniform = [0.0, 1.0, 2.0] }\n', "[low, high]"),
    ('[vary]\n"initial.yaw" = { loguniform = [0.0, 1.0] }\n', "0 < low"),
    ('[vary]\n"initial.yaw" = { normal = [0.0, -1.0] }\n', "std must be >= 0"),
    ('[vary]\n"initial.yaw" = { choice = [] }\n', "non-empty list"),
    ('[vary]\n"initial.euler" = { uniform_rotation = true }\n', "planar vehicle's attitude is initial.yaw"),
    ('[vary]\n"environment.current" = { uniform = [0.0, 0.5] }\n', "vehicles in a fluid"),
    ('[vary]\n"initial.spin" = { uniform = [0.0, 1.0] }\n', 'vary."initial.spin"'),
    ('[vary]\n"controller.model.colour_scale" = { uniform = [0.9, 1.1] }\n', "mass_scale"),
    ('[vary]\n"reference.wobble" = { uniform = [0.9, 1.1] }\n', "unicycle reference"),
    ('[vary]\n"duration" = { uniform = [1.0, 2.0] }\n', "also in [set]"),
    ('[grid]\n"controller.rate" = []\n', "non-empty list"),
    # issue 20: an OverflowError after the directory existed, and a grid built in memory (7.6 GB) first
    ('[vary]\n"initial.yaw" = { uniform = [-1e308, 1e308] }\n', "too wide to draw from"),
    ('[grid]\n"initial.yaw" = [' + ", ".join(["0.0"] * 1000) + ']\n"controller.ke" = ['
     + ", ".join(["0.4"] * 1000) + ']\n"controller.rate" = [' + ", ".join(["1000.0"] * 1000) + "]\n",
     "more than the limit"),
]


@pytest.mark.parametrize("body, needle", BAD, ids=[b[1] for b in BAD])
def test_a_bad_campaign_file_is_one_line_exit_2_and_no_output(tmp_path, capsys, body, needle):
    _refused(tmp_path, capsys, 'name = "b"\nscenario = "hovercraft_unicycle"\nsamples = 2\n[set]\nduration = 1.0\n' + body,
             needle)


def _refused(tmp_path, capsys, text: str, needle: str) -> None:
    """``text`` as a campaign file is refused: exit 2, one line naming ``needle``, no output directory."""
    p = tmp_path / "bad.toml"
    p.write_text(text)
    out = tmp_path / "out"
    code, _, err = run_cli(["campaign", str(p), "--out", str(out)], capsys)
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert not out.exists()


@pytest.mark.parametrize("head, needle", [
    ('name = "b"\nscenario = "hovercraft_unicycle"\nsamples = 0\n', "samples"),
    ('name = "b"\nscenario = "hovercraft_unicycle"\nsamples = 2.5\n', "samples"),
    ('name = "b"\nscenario = "no_such_scenario"\nsamples = 2\n', "unknown scenario 'no_such_scenario'"),
    ('name = "b"\nscenario = "missing.toml"\nsamples = 2\n', "no such scenario file"),
    ('scenario = "hovercraft_unicycle"\nsamples = 2\n', "name: is required"),
    ('name = "b"\nscenario = "hovercraft_unicycle"\nsamples = 2\ntimeout_s = -1.0\n', "timeout_s"),
    ('name = "b"\nscenario = "hovercraft_unicycle"\nsamples = 2\n[set]\n"controller.ke" = -1.0\n', "controller.ke"),
    ('name = "b\n', "not valid TOML"),
])
def test_bad_top_level_values_are_refused(tmp_path, capsys, head, needle):
    _refused(tmp_path, capsys, head, needle)


def test_a_missing_campaign_file_is_refused(tmp_path, capsys):
    code, _, err = run_cli(["campaign", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "no such file" in err


# --- draws ---------------------------------------------------------------------------------------


def test_draws_depend_only_on_seed_and_index(tmp_path):
    a = load(_file(tmp_path, samples=4, name="a.toml"))
    b = load(_file(tmp_path, samples=9, name="b.toml"))
    assert a.total == 8 and b.total == 18
    assert [draws(a, i) for i in range(a.total)] == [draws(b, i) for i in range(a.total)]
    assert draws(a, 2) != draws(a, 4)
    # a grid point crosses every random draw: samples 2r and 2r + 1 share their random values
    assert {k: v for k, v in draws(a, 4).items() if k != "controller.rate"} == \
           {k: v for k, v in draws(a, 5).items() if k != "controller.rate"}


def test_adding_a_key_leaves_the_other_keys_draws_alone(tmp_path):
    a = load(_file(tmp_path, name="a.toml"))
    b = load(_file(tmp_path, name="b.toml", extra='"controller.model.mass_scale" = { normal = [1.0, 0.1] }\n'))
    for i in range(a.total):
        db = draws(b, i)
        assert all(db[k] == v for k, v in draws(a, i).items())


def test_distributions_draw_what_they_say(tmp_path):
    extra = ('"initial.velocity" = { uniform = [0.5, 1.5] }\n'
             '"initial.angular_velocity" = { loguniform = [0.01, 1.0] }\n'
             '"controller.model.mass_scale" = { normal = [1.0, 0.1] }\n')
    c = load(_file(tmp_path, samples=2000, extra=extra))
    d = [draws(c, 2 * r) for r in range(2000)]
    pos = np.array([x["initial.position"] for x in d])
    assert pos.min() >= -2.0 and pos.max() <= 2.0 and abs(pos.mean()) < 0.1
    speed = np.linalg.norm([x["initial.velocity"] for x in d], axis=1)
    assert speed.min() >= 0.5 and speed.max() <= 1.5  # a scalar distribution on a vector key: its magnitude
    w = np.array([x["initial.angular_velocity"] for x in d])
    assert w.min() >= 0.01 and w.max() <= 1.0 and abs(np.log10(w).mean() + 1.0) < 0.05  # uniform in log
    ms = np.array([x["controller.model.mass_scale"] for x in d])
    assert abs(ms.mean() - 1.0) < 0.01 and abs(ms.std() - 0.1) < 0.01  # 2000 draws: 4-5 standard errors
    assert {x["controller.ke"] for x in d} == {0.4, 0.8}


def test_uniform_rotation_is_uniform_on_so3(tmp_path):
    p = tmp_path / "auv.toml"
    p.write_text('name = "a"\nscenario = "auv_helix"\nsamples = 4000\n[vary]\n'
                 '"initial.euler" = { uniform_rotation = true }\n')
    c = load(p)
    R = np.array([euler_to_rot(np.array(draws(c, i)["initial.euler"])) for i in range(c.total)])
    # Haar measure: E[R] = 0 and E[trace R] = 0; each entry has variance 1/3 (standard error 0.009 here)
    assert np.abs(R.mean(axis=0)).max() < 0.05
    assert abs(np.trace(R, axis1=1, axis2=2).mean()) < 0.05
    assert abs(R[:, 2, 2].var() - 1 / 3) < 0.03
    assert (R[:, 2, 2] < -0.9).any()  # upside down is drawn


# --- running -------------------------------------------------------------------------------------


@pytest.mark.physics
@pytest.mark.physics
def test_samples_and_set_on_the_command_line_are_the_file_changed_and_recorded(tmp_path, capsys):
    # A campaign could not be shrunk or changed from the command line; now --samples and --set change it,
    # and the campaign.toml beside the results is the file as changed, so it reruns to the same table.
    f = _file(tmp_path, samples=5, duration=2.0)
    code, _, err = run_cli(["campaign", str(f), "--out", str(tmp_path / "cli"), "--quiet", "--workers", "1",
                            "--samples", "2", "--set", "duration=0.3", "--set", "controller.K_phi=2.5"], capsys)
    assert code == 0, err
    literal = _file(tmp_path, samples=2, duration=0.3, extra='', name="lit.toml")
    literal.write_text(literal.read_text().replace("[vary]", "\"controller.K_phi\" = 2.5\n\n[vary]"))
    assert run_cli(["campaign", str(literal), "--out", str(tmp_path / "lit"), "--quiet", "--workers", "1"],
                   capsys)[0] == 0
    assert _table(tmp_path / "cli") == _table(tmp_path / "lit")  # 4 rows: 2 samples x the 2-point grid
    written = tmp_path / "cli" / "campaign.toml"
    assert '"--samples", "2", "--set", "duration=0.3"' in written.read_text().splitlines()[0]
    assert run_cli(["campaign", str(written), "--out", str(tmp_path / "again"), "--quiet", "--workers", "1"],
                   capsys)[0] == 0
    assert _table(tmp_path / "again") == _table(tmp_path / "cli")
    # a resume of the changed campaign with the file as it is would mix two campaigns' rows: refused
    code, _, err = run_cli(["campaign", str(f), "--out", str(tmp_path / "cli"), "--resume", "--quiet"], capsys)
    assert code == 2 and "other inputs" in err


@pytest.mark.parametrize("extra, key", [(["--samples", "0"], "--samples"), (["--set", "controller.nokey=1"],
                                                                             "controller.nokey")])
def test_bad_samples_or_set_on_the_command_line_is_one_line(tmp_path, capsys, extra, key):
    code, _, err = run_cli(["campaign", str(_file(tmp_path)), "--out", str(tmp_path / "o"), *extra], capsys)
    assert code == 2 and key in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.physics
def test_one_and_two_workers_give_the_same_table(tmp_path, capsys):
    f = _file(tmp_path)
    for n in (1, 2):
        code, out, _ = run_cli(["campaign", str(f), "--out", str(tmp_path / f"w{n}"), "--workers", str(n), "--quiet"],
                            capsys)
        assert code == 0 and f"{n} local workers" in out
    assert _text_without_wall_time(tmp_path / "w1") == _text_without_wall_time(tmp_path / "w2")
    rows = _table(tmp_path / "w1")
    assert [int(r["sample"]) for r in rows] == list(range(6)) and {r["status"] for r in rows} == {"ok"}
    agg = json.loads((tmp_path / "w1" / "campaign.json").read_text())
    assert agg["completed"] == agg["samples"] == 6 and agg["status_counts"]["ok"] == 6
    assert agg["backend"] == "local" and agg["workers"] == 1
    tr = np.load(tmp_path / "w1" / "traces.npz")
    assert list(tr["sample"]) == list(range(6)) and tr["e"].shape == (6, 256)
    for name in ("error_traces.png", "final_error_hist.png", "final_error_vs_keys.png", "start_positions.png"):
        assert (tmp_path / "w1" / "figures" / name).stat().st_size > 1000


@pytest.mark.physics
def test_the_bound_holds_on_a_small_nominal_campaign_and_a_sample_replays(tmp_path, capsys):
    f = _file(tmp_path, samples=3, duration=40.0)
    code, _, _ = run_cli(["campaign", str(f), "--out", str(tmp_path / "c"), "--quiet", "--keep-logs"], capsys)
    rows = _table(tmp_path / "c")
    assert code == 0 and all(r["status"] == "ok" and r["theorem1.error_bound.holds"] == "true" for r in rows)
    assert all(float(r["theorem1.error_bound.margin_min"]) > 0 for r in rows)
    assert all(r["theorem1.plant"] == "mujoco" for r in rows)
    # the paper's gains with k_e = 0.4 certify epsilon = 0.6875 m; with k_e = 0.8, a = 1.6 / 5.5 puts a/2
    # above lambda_phi = 4 / 5.5^2, which then binds: gamma = a - lambda_phi
    eps = {r["controller.ke"]: float(r["theorem1.epsilon_m"]) for r in rows}
    lam_phi = 4 / 5.5**2
    assert_allclose([eps["0.4"], eps["0.8"]], [0.6875, 0.05 / np.sqrt(lam_phi * (1.6 / 5.5 - lam_phi))], rtol=1e-12)
    code, _, _ = run_cli(["campaign", str(f), "--sample", "3", "--out", str(tmp_path / "r3")], capsys)
    summary = json.loads((tmp_path / "r3" / "summary.json").read_text())
    kept = json.loads((tmp_path / "c" / "runs" / "3" / "summary.json").read_text())
    row = rows[3]
    for key in ("status", "final_position_error_m", "max_abs_u2", "min_sigma_B"):
        assert row[key] == fmt(summary[key]), key  # the row's text reads back to the replay's value
        assert kept[key] == summary[key], key
    replayed = theorem1.flatten(summary["theorem1"])
    for key in theorem1.COLUMNS:
        assert row[key] == fmt(replayed[key]), key
    assert kept["theorem1"] == summary["theorem1"]


@pytest.mark.physics
def test_invalid_draws_are_rows_not_crashes(tmp_path, capsys):
    f = _file(tmp_path, samples=6, duration=0.5, extra='"controller.model.mass_scale" = { normal = [0.0, 1.0] }\n')
    code, _, _ = run_cli(["campaign", str(f), "--out", str(tmp_path / "c"), "--quiet", "--workers", "1"], capsys)
    rows = _table(tmp_path / "c")
    bad = [r for r in rows if r["status"] == "invalid"]
    assert code == 0 and len(rows) == 12 and bad
    assert all("controller.model.mass_scale" in r["message"] and float(r["controller.model.mass_scale"]) < 1e-3
               for r in bad)
    # the valid draws ran (a badly mismatched nominal model may well diverge: that is a result, not an error)
    assert all(r["status"] in ("ok", "diverged") for r in rows if float(r["controller.model.mass_scale"]) > 1e-3)


def _start(args, cwd) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "mjtrack", *args], cwd=cwd, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _rows_written(d: Path, table: str = "runs.csv") -> int:
    try:
        return max(0, (d / table).read_text().count("\n") - 1)
    except OSError:
        return 0


def interrupt_after(args: list[str], out: Path, rows: int, cwd: Path, table: str = "runs.csv",
                    wait_s: float = 120.0) -> None:
    """Run ``mjtrack ARGS`` (writing ``out``) and SIGINT it once ``rows`` rows of ``out/table`` are on disk; the
    interrupt must end it with 130, one message naming --resume and no traceback (a campaign, a falsification
    and a margins search alike)."""
    proc = _start(args, cwd)
    deadline = time.time() + wait_s
    while _rows_written(out, table) < rows and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err and "--resume" in err, err


def _children(pid: int) -> list[int]:
    """Child processes of ``pid``, from /proc (no procps needed)."""
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:  # the field after the state is the parent's pid
            kids.append(int(stat.parent.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.physics
def test_workers_die_with_a_killed_parent(tmp_path):
    # kill -KILL of the campaign's parent left both workers running (each held its own end of its pipe).
    f = _file(tmp_path, samples=8, duration=30.0)
    proc = _start(["campaign", str(f), "--out", str(tmp_path / "c"), "--quiet", "--workers", "2"], tmp_path)
    deadline = time.time() + 600  # a first row: both workers are up (600 s leaves room for a cold compile)
    while _rows_written(tmp_path / "c") < 1 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    workers = _children(proc.pid)
    assert len(workers) >= 2, proc.communicate()[1]
    proc.kill()
    proc.wait()
    deadline = time.time() + 10
    while any(_alive(w) for w in workers) and time.time() < deadline:
        time.sleep(0.05)
    assert not any(_alive(w) for w in workers)


@pytest.mark.physics
def test_two_resumes_at_once_one_runs_and_the_other_is_refused(tmp_path, capsys):
    # The lock used to be taken after warm-up, so two resumes started together both passed the check and
    # both ran. Now the first takes it before anything else and the second is one line, exit 2.
    f = _file(tmp_path, samples=4, duration=10.0)
    out = tmp_path / "c"
    assert run_cli(["campaign", str(f), "--out", str(out), "--quiet"], capsys)[0] == 0
    whole = _text_without_wall_time(out)
    lines = (out / "runs.csv").read_text().splitlines(True)
    (out / "runs.csv").write_text("".join(lines[:3]))  # two rows left: six to rerun
    procs = [_start(["campaign", str(f), "--out", str(out), "--resume", "--quiet", "--workers", "1"], tmp_path)
             for _ in range(2)]
    results = [(p.wait(timeout=600), p.stderr.read()) for p in procs]
    codes = sorted(c for c, _ in results)
    assert codes == [0, 2], results
    refused = next(err for c, err in results if c == 2)
    assert "being written by a running campaign" in refused and len(refused.strip().splitlines()) == 1
    assert _text_without_wall_time(out) == whole and lock_holder(out) is None


@pytest.mark.physics
def test_an_interrupted_campaign_resumed_equals_an_uninterrupted_one(tmp_path, capsys):
    f = _file(tmp_path, samples=4, duration=12.0)
    code, _, _ = run_cli(["campaign", str(f), "--out", str(tmp_path / "whole"), "--quiet"], capsys)
    assert code == 0
    part = tmp_path / "part"
    interrupt_after(["campaign", str(f), "--out", str(part), "--quiet", "--workers", "2"], part, 2, tmp_path)
    done = _rows_written(part)
    assert 2 <= done < 8
    agg = json.loads((part / "campaign.json").read_text())
    assert agg["completed"] == done and agg["samples"] == 8
    code, _, _ = run_cli(["campaign", str(f), "--out", str(part), "--resume", "--quiet"], capsys)
    assert code == 0
    assert _text_without_wall_time(part) == _text_without_wall_time(tmp_path / "whole")
    a, b = np.load(part / "traces.npz"), np.load(tmp_path / "whole" / "traces.npz")
    assert all(np.array_equal(a[k], b[k], equal_nan=True) for k in ("sample", "t", "e", "V3"))


@pytest.mark.physics
def test_resume_drops_a_row_cut_short_by_a_crash(tmp_path, capsys):
    f = _file(tmp_path, samples=2, duration=1.0)
    whole, part = tmp_path / "whole", tmp_path / "part"
    for d in (whole, part):
        assert run_cli(["campaign", str(f), "--out", str(d), "--quiet"], capsys)[0] == 0
    text = (part / "runs.csv").read_text()
    lines = text.splitlines(keepends=True)
    (part / "runs.csv").write_text("".join(lines[:3]) + lines[3][:17])  # a crash mid-line
    tb = (part / "traces.bin").read_bytes()
    (part / "traces.bin").write_bytes(tb[: len(tb) // 2 + 100])  # and mid-record
    assert run_cli(["campaign", str(f), "--out", str(part), "--resume", "--quiet"], capsys)[0] == 0
    assert _text_without_wall_time(part) == _text_without_wall_time(whole)


def test_resume_refuses_another_campaigns_directory(tmp_path, capsys):
    d = tmp_path / "c"
    d.mkdir()
    code, _, err = run_cli(["campaign", str(_file(tmp_path)), "--out", str(d), "--resume"], capsys)
    assert code == 2 and "not a campaign directory" in err
    code, _, err = run_cli(["campaign", str(_file(tmp_path)), "--out", str(d)], capsys)
    assert code == 2 and "already exists" in err


@pytest.mark.physics
def test_a_worker_that_dies_idle_is_replaced_and_its_next_sample_runs(tmp_path, monkeypatch):
    # A worker killed between two samples has no sample to fail: the next one it was given goes to a
    # fresh worker. (Once the compiled loop made a 40 s sample take 0.6 s, the killed-worker test
    # below sometimes killed an idle worker, and the executor raised BrokenPipeError.)
    from mjtrack.studies import campaign
    from mjtrack.studies.campaign import execute

    camp = campaign.load(_file(tmp_path, samples=2, duration=1.0))
    real_init, killed = execute._Worker.__init__, []

    def dies_at_once(self, *args):
        real_init(self, *args)
        if not killed:
            self.proc.kill()
            self.proc.join()
            killed.append(self.proc.pid)

    monkeypatch.setattr(execute._Worker, "__init__", dies_at_once)
    outs = []
    ex = execute.LocalExecutor(camp, 2, None)
    try:
        ex.run(list(range(camp.total)), outs.append)
    finally:
        ex.close()
    assert killed and sorted(o.sample for o in outs) == list(range(camp.total))
    assert all(o.row["status"] == "ok" for o in outs)


@pytest.mark.physics
def test_a_killed_worker_is_a_lost_row_the_campaign_finishes_and_resume_reruns_it(tmp_path, capsys):
    # Its row used to be an "error" forever: --resume never reran it, so the table never equalled an
    # uninterrupted one. A sample lost to its worker's death is now "lost", which resume reruns.
    # 400 s of simulation per sample (about 6 s of wall time) so that the kill lands inside a sample; one
    # sample on the 2-point grid gives each of the two workers one run, so one is killed and one finishes.
    f = _file(tmp_path, samples=1, duration=400.0)
    out = tmp_path / "c"
    proc = _start(["campaign", str(f), "--out", str(out), "--quiet", "--workers", "2"], tmp_path)
    deadline = time.time() + 120
    victims = []
    while time.time() < deadline and proc.poll() is None and not victims:
        if lock_holder(out) is not None:
            victims = _children(proc.pid)
        time.sleep(0.05)
    assert victims, "no worker processes appeared"
    time.sleep(0.5)  # let it start a sample
    os.kill(victims[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    rows = _table(out)
    lost = [r for r in rows if r["status"] == "lost"]
    assert len(rows) == 2 and len(lost) == 1 and "killed by SIGKILL" in lost[0]["message"]
    assert all(r["status"] == "ok" for r in rows if r not in lost)
    assert run_cli(["campaign", str(f), "--out", str(out), "--resume", "--quiet"], capsys)[0] == 0
    assert all(r["status"] == "ok" for r in _table(out)) and len(_table(out)) == 2


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def dask_cluster(workers: int):
    """A real ``dask scheduler`` on 127.0.0.1 with ``workers`` single-threaded ``dask worker`` processes; yields
    its address, and stops them all afterwards."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], env=ENV, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        time.sleep(1.0)
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers",
                                       str(workers), "--nthreads", "1", "--no-dashboard"], env=ENV,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
            p.wait(30)


@pytest.mark.physics
def test_a_real_dask_cluster_gives_the_identical_table(tmp_path, capsys):
    pytest.importorskip("distributed", reason="the cluster extra (pip install 'mjtrack[cluster]') is not installed")
    f = _file(tmp_path, samples=2, duration=2.0)
    assert run_cli(["campaign", str(f), "--out", str(tmp_path / "local"), "--quiet"], capsys)[0] == 0
    with dask_cluster(workers=2) as address:
        code, out, err = run_cli(["campaign", str(f), "--out", str(tmp_path / "dask"), "--scheduler", address,
                                  "--quiet"], capsys)
        assert code == 0, err
    assert _text_without_wall_time(tmp_path / "dask") == _text_without_wall_time(tmp_path / "local")
    agg = json.loads((tmp_path / "dask" / "campaign.json").read_text())
    assert agg["backend"] == "dask" and agg["workers"] == 2


@pytest.mark.physics
def test_an_unreachable_scheduler_is_one_line(tmp_path, capsys):
    code, _, err = run_cli(["campaign", str(_file(tmp_path)), "--out", str(tmp_path / "o"), "--scheduler",
                         f"tcp://127.0.0.1:{_free_port()}"], capsys)
    assert code == 2 and "--scheduler" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


@pytest.mark.physics
def test_plot_redraws_a_campaign(tmp_path, capsys):
    f = _file(tmp_path, samples=1, duration=1.0)
    assert run_cli(["campaign", str(f), "--out", str(tmp_path / "c"), "--quiet"], capsys)[0] == 0
    for p in (tmp_path / "c" / "figures").iterdir():
        p.unlink()
    code, out, _ = run_cli(["plot", str(tmp_path / "c")], capsys)
    assert code == 0 and "error_traces.png" in out and (tmp_path / "c" / "figures" / "error_traces.png").exists()


@pytest.mark.physics
def test_figures_draw_a_density_above_a_few_hundred_runs(tmp_path):
    from mjtrack.studies.campaign import report

    n, t = 400, np.linspace(0.0, 100.0, 256)
    rng = np.random.default_rng(0)
    e = (rng.uniform(1, 20, (n, 1)) * np.exp(-0.1 * t) + 0.3).astype(np.float32)
    np.savez(tmp_path / "traces.npz", sample=np.arange(n), t=np.tile(t, (n, 1)), e=e, V3=0.5 * e**2)
    header = ["sample", "seed", "initial.position[0]", "initial.position[1]", "status", "message",
              "final_position_error_m", "theorem1.epsilon_m", "theorem1.lambda_per_s", "theorem1.time_to_epsilon_s",
              "theorem1.error_bound.robustness", "theorem1.decay.robustness"]
    rows = [dict(zip(header, [str(i), "1", f"{rng.uniform(-5, 5)}", f"{rng.uniform(-5, 5)}",
                              "ok" if i % 7 else "diverged", "", f"{e[i, -1]}", "0.6875", "0.0727", "30.0",
                              f"{rng.uniform(-0.1, 1)}", f"{rng.uniform(-1e-6, 1)}"]))
            for i in range(n)]
    paths = report.write_figures(tmp_path, header, rows, {"campaign": "synthetic"})
    assert [p.name for p in paths] == list(report.FIGURES) and all(p.stat().st_size > 1000 for p in paths)
    agg = report.aggregate(rows, {"campaign": "synthetic", "scenario": "s", "samples": n,
                                          "wall_time_s": 1.0, "workers": 2, "backend": "local"})
    assert agg["status_counts"]["diverged"] == len(range(0, n, 7)) and agg["completed"] == n
    assert agg["theorem1"]["runs_with_law"] == 0  # no verdict columns: nothing to count
    # with controller.type varied: each controller's median is drawn over the density, and counted apart
    header.insert(4, "controller.type")
    for i, r in enumerate(rows):
        r["controller.type"] = ("aguiar-hespanha", "lookahead")[i % 2]
    again = tmp_path / "again"  # a directory of its own: no manifest lists the first figures, so none is replaced
    again.mkdir()
    (again / "traces.npz").write_bytes((tmp_path / "traces.npz").read_bytes())
    paths = report.write_figures(again, header, rows, {"campaign": "synthetic"})
    assert all(p.stat().st_size > 1000 for p in paths)
    agg = report.aggregate(rows, {"campaign": "synthetic", "scenario": "s", "samples": n,
                                  "wall_time_s": 1.0, "workers": 2, "backend": "local"})
    assert [part["completed"] for part in agg["by_controller"].values()] == [n // 2, n // 2]


def test_uniform_rotation_needs_an_attitude_key(tmp_path, capsys):
    _refused(tmp_path, capsys, 'name = "a"\nscenario = "auv_helix"\nsamples = 2\n[vary]\n'
                               '"initial.position" = { uniform_rotation = true }\n',
             "applies to initial.euler or initial.quaternion only")


@pytest.mark.physics
def test_a_sample_over_its_time_limit_is_a_timeout_row(tmp_path, capsys):
    f = _file(tmp_path, samples=1, duration=300.0)
    f.write_text(f.read_text().replace("seed = 11\n", "seed = 11\ntimeout_s = 0.3\n"))
    code, _, _ = run_cli(["campaign", str(f), "--out", str(tmp_path / "c"), "--quiet"], capsys)
    rows = _table(tmp_path / "c")
    assert code == 0 and [r["status"] for r in rows] == ["timeout", "timeout"]
    assert all("wall-time limit" in r["message"] for r in rows)
    # a run cut short is neither bounded nor unbounded: its verdict stays open, never "held"
    assert all(r["theorem1.bounded"] == "" and r["theorem1.holds"] != "true" for r in rows)


@pytest.mark.physics
def test_a_sample_that_raises_is_an_error_row_and_the_rest_run(tmp_path, capsys, monkeypatch):
    from mjtrack.sim import runner

    real = runner.run

    def flaky(setup, plant, **kw):  # the workers are forked, so they inherit this
        if setup.name.endswith("[1]"):
            raise RuntimeError("boom")
        setup.duration = 0.05
        return real(setup, plant, **kw)

    monkeypatch.setattr(runner, "run", flaky)
    f = _file(tmp_path, samples=2, duration=0.05)
    code, _, _ = run_cli(["campaign", str(f), "--out", str(tmp_path / "c"), "--quiet", "--workers", "2"], capsys)
    rows = _table(tmp_path / "c")
    assert code == 0 and [r["status"] for r in rows] == ["ok", "error", "ok", "ok"]
    assert rows[1]["message"].startswith("RuntimeError: boom at ")


@pytest.mark.physics
def test_threads_of_one_process_do_not_mix_their_runs(tmp_path):
    # A dask worker with --nthreads > 1 calls run_sample from several threads; MuJoCo's warning handler
    # and the AUV's completion callback are process-global, so samples must not overlap in one process.
    import threading

    from mjtrack.studies.campaign.worker import run_sample

    p = tmp_path / "auv.toml"
    p.write_text('name = "a"\nscenario = "auv_helix"\nsamples = 4\n[set]\nduration = 2.0\n[vary]\n'
                 '"initial.euler" = { uniform_rotation = true }\n')
    camp = load(p)
    alone = [run_sample(camp, i).row for i in range(4)]
    together = [None] * 4

    def one(i):
        together[i] = run_sample(camp, i).row

    threads = [threading.Thread(target=one, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]  # noqa: E731
    assert strip(together) == strip(alone)


def test_set_takes_model_keys_and_nested_tables(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text('name = "s"\nscenario = "hovercraft_unicycle"\nsamples = 1\n[set]\nduration = 0.5\n'
                 '"controller.model.inertia_scale" = 0.9\n[set.controller.model]\nmass_scale = 1.2\n'
                 '[set.disturbance.sensor_noise]\nposition = 0.01\n')
    camp = load(p)
    assert camp.base["controller"]["model"] == {"inertia_scale": 0.9, "mass_scale": 1.2}
    assert camp.base["disturbance"]["sensor_noise"] == {"position": 0.01}
    p.write_text(p.read_text().replace("mass_scale = 1.2", "colour_scale = 1.2"))
    _refused(tmp_path, capsys, p.read_text(), "controller.model.colour_scale: unknown key (accepted: mass_scale")


# --- controllers side by side ----------------------------------------------------------------------

CONTROLLERS = """
name = "ctl"
scenario = "{scenario}"
samples = {samples}
seed = 5

[set]
duration = {duration}

[vary]
"initial.position" = {{ uniform = [[-3.0, -3.0], [3.0, 3.0]] }}
{vary}
[grid]
{grid}
"""


def _controllers(scenario="hovercraft_unicycle", samples=2, duration=3.0, vary="",
                 grid='"controller.type" = ["aguiar-hespanha", "lookahead"]') -> str:
    return CONTROLLERS.format(scenario=scenario, samples=samples, duration=duration, vary=vary, grid=grid)


@pytest.mark.parametrize("kwargs, needle", [
    (dict(grid='"controller.type" = ["aguiar-hespanha", "pid"]'),
     "grid.\"controller.type\": expected 'aguiar-hespanha' (the scenario's own) or a built-in baseline"),
    (dict(grid='"controller.type" = ["aguiar-hespanha", "geometric-se3"]'),
     'grid."controller.type": geometric-se3 needs u1 a thrust along body z'),
    (dict(scenario="hovercraft_unicycle_lookahead", grid='"controller.type" = ["lookahead", "aguiar-hespanha"]'),
     "the paper's law needs the scenario's own gains"),
    (dict(grid='"controller.type" = ["lookahead", "lookahead"]'), "distinct controller names"),
    (dict(grid='"controller.type" = ["lookahead", 3]'), "expected controller names (strings), got 3"),
    (dict(vary='"controller.ke" = { choice = [0.4, 0.8] }'),
     "vary.\"controller.ke\": applies to the scenario's own controller only"),
    (dict(grid='"controller.rate" = [100.0]', vary='"controller.type" = { uniform = [0.0, 1.0] }'),
     "vary.\"controller.type\".uniform: controller.type takes choice"),
])
def test_a_bad_controller_choice_is_refused_before_any_run(tmp_path, capsys, kwargs, needle):
    _refused(tmp_path, capsys, _controllers(**kwargs), needle)


@pytest.mark.physics
def test_a_campaign_compares_controllers_on_the_same_draws(tmp_path, capsys):
    f = tmp_path / "ctl.toml"
    f.write_text(_controllers(vary='"controller.model.mass_scale" = { uniform = [0.8, 1.2] }'))
    code, out, _ = run_cli(["campaign", str(f), "--out", str(tmp_path / "c"), "--workers", "1"], capsys)
    assert code == 0
    rows = _table(tmp_path / "c")
    assert [r["controller.type"] for r in rows] == ["aguiar-hespanha", "lookahead"] * 2
    for a, b in (rows[0:2], rows[2:4]):  # the grid crosses each draw with each controller
        assert a["initial.position[0]"] == b["initial.position[0]"] and a["seed"] == b["seed"]
        assert a["controller.model.mass_scale"] == b["controller.model.mass_scale"]
        assert a["theorem1.holds"] in ("true", "false") and b["theorem1.holds"] == ""  # Theorem 1 is the law's only
    agg = json.loads((tmp_path / "c" / "campaign.json").read_text())
    assert list(agg["by_controller"]) == ["aguiar-hespanha", "lookahead"]
    assert all(part["completed"] == 2 and part["status_counts"]["ok"] == 2 for part in agg["by_controller"].values())
    lookahead = [float(r["final_position_error_m"]) for r in rows if r["controller.type"] == "lookahead"]
    assert agg["by_controller"]["lookahead"]["final_position_error_m"]["max"] == max(lookahead)
    assert "  lookahead: 2 runs (ok 2)" in out
    # a baseline's sample is the run `mjtrack compare` makes of that start: the same table as its controller's
    code, _, _ = run_cli(["campaign", str(f), "--sample", "1", "--out", str(tmp_path / "s1")], capsys)
    scen = (tmp_path / "s1" / "scenario.toml").read_text()
    assert code == 0 and 'type = "lookahead"' in scen and "mass_scale" in scen and "ke =" not in scen
    replay = json.loads((tmp_path / "s1" / "summary.json").read_text())
    assert rows[1]["final_position_error_m"] == fmt(replay["final_position_error_m"])


@pytest.mark.physics
def test_a_drawn_controller_runs_with_its_own_table(tmp_path, capsys):
    f = tmp_path / "choice.toml"
    f.write_text(_controllers(samples=6, duration=1.0, grid='"controller.rate" = [100.0]',
                              vary='"controller.type" = { choice = ["aguiar-hespanha", "lookahead"] }'))
    code, _, _ = run_cli(["campaign", str(f), "--out", str(tmp_path / "c"), "--workers", "1"], capsys)
    rows = _table(tmp_path / "c")
    assert code == 0 and all(r["status"] == "ok" for r in rows)
    drawn = [r["controller.type"] for r in rows]
    assert set(drawn) == {"aguiar-hespanha", "lookahead"}  # (seed 5 draws both among six)
    for i, name in enumerate(drawn):  # each row is the controller it names: the law's rows alone carry its bound
        assert (rows[i]["theorem1.epsilon_m"] != "") == (name == "aguiar-hespanha")


@pytest.mark.physics
def test_a_campaign_on_both_plants_tells_the_sampled_loop_from_the_theorem(tmp_path, capsys):
    # ship_circle's gains on MuJoCo at 5 ms break (15) (tests/test_theorem1.py); the same starts under the
    # continuous loop keep it. Each check is counted per plant, with its Clopper-Pearson bound.
    f = tmp_path / "plants.toml"
    f.write_text('name = "ship_plants"\nscenario = "ship_circle"\nsamples = 2\nseed = 1\n'
                 'plant = ["mujoco", "continuous"]\n[set]\nduration = 20.0\n'
                 '[vary]\n"initial.yaw" = { uniform = [1.4, 1.7] }\n')
    code, out, _ = run_cli(["campaign", str(f), "--out", str(tmp_path / "c"), "--workers", "1", "--quiet"], capsys)
    assert code == 0
    rows = _table(tmp_path / "c")
    assert [r["plant"] for r in rows] == ["mujoco", "continuous"] * 2
    assert [r["theorem1.plant"] for r in rows] == [r["plant"] for r in rows]
    assert [r["theorem1.decay.holds"] for r in rows] == ["false", "true"] * 2
    agg = json.loads((tmp_path / "c" / "campaign.json").read_text())
    sampled, theorem = agg["by_plant"]["mujoco"]["theorem1"], agg["by_plant"]["continuous"]["theorem1"]
    assert sampled["plant"] == "mujoco" and theorem["plant"] == "continuous"
    assert sampled["checks"]["decay"] == {"runs": 2, "held": 0, "violated": 2, "fraction_held": 0.0,
                                          "violation_upper_95": 1.0}
    assert theorem["checks"]["holds"]["held"] == 2
    assert_allclose(theorem["checks"]["holds"]["violation_upper_95"], theorem1.clopper_pearson_upper(0, 2))
    assert agg["theorem1"]["plant"] == ["continuous", "mujoco"] and agg["theorem1"]["checks"]["decay"]["runs"] == 4
    assert "  continuous: Theorem 1 on continuous: held in 2 of 2 judged runs" in out
    # --sample replays a row on its own plant
    code, _, _ = run_cli(["campaign", str(f), "--sample", "1", "--out", str(tmp_path / "s1")], capsys)
    replay = json.loads((tmp_path / "s1" / "summary.json").read_text())
    assert code == 0 and replay["plant"] == "continuous" and replay["theorem1"]["decay"]["holds"] is True


def test_an_unknown_plant_is_refused_by_name(tmp_path, capsys):
    for value in ('"rk4"', '[]', '["mujoco", "mujoco"]', '3'):
        _refused(tmp_path, capsys, f'name = "a"\nscenario = "ship_circle"\nsamples = 2\nplant = {value}\n',
                 "plant: expected one of mujoco, ode, continuous")


def test_a_grid_point_is_the_product_s_without_building_the_product(tmp_path):
    import itertools

    f = tmp_path / "g.toml"
    f.write_text('name = "g"\nscenario = "hovercraft_unicycle"\nsamples = 2\n[grid]\n"controller.rate" = [1000.0, '
                 '500.0]\n"controller.ke" = [0.4, 0.5, 0.6]\n"initial.yaw" = [0.0, 1.0]\n')
    camp = load(f)
    assert camp.grid_size == 12 and camp.total == 24
    assert [camp.grid_point(g) for g in range(12)] == list(itertools.product(*camp.grid.values()))


def test_a_varied_keys_axis_says_its_unit():
    # The final-error-against-keys panels named the key without its unit.
    from mjtrack.studies.campaign.report import key_unit

    assert [key_unit(k) for k in ("initial.position[0]", "initial.yaw", "initial.velocity", "controller.rate",
                                  "controller.model.mass_scale", "environment.current[2]",
                                  "disturbance.sensor_noise.attitude", "controller.type")] == \
        ["m", "rad", "m/s", "Hz", "x nominal", "m/s", "rad", ""]


@pytest.mark.physics
def test_a_full_disk_under_keep_logs_keeps_the_runs_own_status(tmp_path, monkeypatch):
    # A full disk under --keep-logs made final "error" rows of runs that had simulated to their end.
    import errno

    from mjtrack.studies import campaign
    from mjtrack.studies.campaign import worker

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    (tmp_path / "c.toml").write_text('name = "c"\nscenario = "hovercraft_unicycle"\nsamples = 1\nseed = 1\n'
                                     '[set]\nduration = 0.2\n[vary]\n"initial.yaw" = { uniform = [-1.0, 1.0] }\n')
    camp = campaign.load(tmp_path / "c.toml")
    monkeypatch.setattr(worker, "save_run", full)
    row = worker.run_sample(camp, 0, keep_logs=str(tmp_path / "runs")).row
    assert row["status"] == "ok" and "not kept under --keep-logs (No space left on device)" in row["message"]
