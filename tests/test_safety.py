"""Nothing deleted, nothing half-written, nothing reported "ok" that is not.

Every test that could delete or overwrite works in a temporary directory it makes
itself (pytest's tmp_path), and changes into it where the case is about the
current directory.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mjtrack.sim import runner
from mjtrack.cli import EXIT_OUTPUT, main
from mjtrack.outputs import files, rundir

from conftest import ROOT, SCENARIOS, rehash, run_cli

SHORT = ["--set", "duration=0.3", "--no-figures"]


def _one_line(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def _snapshot(d: Path) -> dict:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


@pytest.fixture
def never_simulate(monkeypatch):
    """Fail the test if a run starts: bad --out or --video must be refused before any simulation."""
    def boom(*a, **k):
        raise AssertionError("simulated although the output was invalid")
    monkeypatch.setattr(runner, "run", boom)


# --- 1. never delete what mjtrack did not write ---------------------------------------------------


@pytest.mark.parametrize("target", [".", "", "./", ".."])
def test_force_refuses_the_current_directory_and_empty(tmp_path, monkeypatch, capsys, never_simulate, target):
    work = tmp_path / "a" / "work"
    work.mkdir(parents=True)
    (work / "keep.txt").write_text("user data")
    monkeypatch.chdir(work)
    before = _snapshot(tmp_path)
    code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", target, "--force", *SHORT], capsys)
    assert code == 2 and "--out" in _one_line(err)
    assert _snapshot(tmp_path) == before


def test_force_refuses_home_root_and_ancestors(tmp_path, monkeypatch, capsys, never_simulate):
    home = tmp_path / "home"
    (home / "cwd").mkdir(parents=True)
    (home / "notes.txt").write_text("mine")
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.chdir(home / "cwd")
    before = _snapshot(tmp_path)
    for target in (str(home), str(tmp_path), "/", str(Path("/").resolve())):
        code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", target, "--force", *SHORT], capsys)
        assert code == 2 and "refusing" in _one_line(err), target
    assert _snapshot(tmp_path) == before


def test_force_refuses_symlinks_files_and_foreign_directories(tmp_path, capsys, never_simulate):
    user = tmp_path / "user_dir"
    user.mkdir()
    (user / "thesis.tex").write_text("years of work")
    link = tmp_path / "link"
    link.symlink_to(user)
    afile = tmp_path / "afile"
    afile.write_text("x")
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "nowhere")
    before = _snapshot(tmp_path)
    cases = [(user, "not an mjtrack run"), (link, "symlink"), (afile, "file"), (dangling, "dangling")]
    for target, hint in cases:
        code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", str(target), "--force", *SHORT], capsys)
        line = _one_line(err)
        assert code == 2 and hint in line, line
    assert _snapshot(tmp_path) == before
    assert dangling.is_symlink() and link.is_symlink()


def test_out_under_a_file_is_refused_before_simulating(tmp_path, capsys, never_simulate):
    (tmp_path / "f").write_text("x")
    code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", str(tmp_path / "f" / "run"), *SHORT], capsys)
    assert code == 2 and "not a directory" in _one_line(err)


def test_video_path_that_is_a_directory_or_under_a_file_is_refused_early(tmp_path, capsys, never_simulate):
    (tmp_path / "v.mp4").mkdir()
    (tmp_path / "f").write_text("x")
    for video, hint in ((tmp_path / "v.mp4", "directory"), (tmp_path / "f" / "v.mp4", "not a directory")):
        code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", str(tmp_path / "o"), "--video", str(video),
                             *SHORT], capsys)
        assert code == 2 and hint in _one_line(err) and "--video" in err
        assert not (tmp_path / "o").exists()


def test_video_never_replaces_a_file_mjtrack_did_not_write(tmp_path, capsys, never_simulate):
    video = tmp_path / "holiday.mp4"
    video.write_bytes(b"not ours")
    for extra in ([], ["--force"]):
        code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", str(tmp_path / "o"), "--video", str(video),
                             *SHORT, *extra], capsys)
        assert code == 2 and "--video" in _one_line(err)
    assert video.read_bytes() == b"not ours"


def test_force_replaces_only_a_marked_run(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "hovercraft_unicycle", "--out", str(out), *SHORT]) == 0
    assert rundir.is_run_dir(out)
    assert main(["run", "hovercraft_unicycle", "--out", str(out), "--force", "--set", "duration=0.4",
                 "--no-figures"]) == 0
    assert json.loads((out / "summary.json").read_text())["steps"] == 400
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # no temporaries or old copies left


@pytest.mark.parametrize("force", [[], ["--force"]])
def test_an_output_of_another_kind_is_named_for_what_it_is(tmp_path, capsys, never_simulate, force):
    # compare --out onto a run directory said "pass --force to replace an earlier comparison" and, with
    # --force, that the directory had no .mjtrack-run although it had one (a run's).
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    rundir.mark_run(out, "run")
    before = _snapshot(tmp_path)
    code, _, err = run_cli(["compare", "hovercraft_unicycle", "--controllers", "aguiar-hespanha,lookahead",
                            "--out", str(out), *force], capsys)
    line = _one_line(err)
    assert code == 2 and "is an mjtrack run directory, not a comparison" in line, line
    assert _snapshot(tmp_path) == before


@pytest.mark.physics
def test_force_replaces_an_earlier_comparison_and_nothing_a_user_put_in_it(tmp_path, capsys):
    # A comparison's own run directories (at its top, not under a listed folder as a campaign's runs/<i>/)
    # were taken for foreign files, so --force refused every earlier comparison.
    argv = ["compare", "hovercraft_unicycle", "--controllers", "aguiar-hespanha,lookahead", "--out",
            str(tmp_path / "k"), "--set", "duration=0.05", "--no-figures", "--quiet"]
    assert run_cli(argv, capsys)[0] == 0
    assert run_cli([*argv, "--force"], capsys)[0] == 0
    mine = tmp_path / "k" / "lookahead" / "notes.txt"
    mine.write_text("mine")
    code, _, err = run_cli([*argv, "--force"], capsys)
    assert code == 2 and "notes.txt" in _one_line(err) and mine.read_text() == "mine"


@pytest.mark.parametrize("command", ["plot", "render"])
def test_plot_and_render_name_a_comparison_directory_and_its_runs(tmp_path, capsys, command):
    # They said "not a run directory (no log.csv)" of a comparison, which holds one run per controller.
    k = tmp_path / "k"
    (k / "lookahead").mkdir(parents=True)
    rundir.mark_run(k / "lookahead", "run")
    rundir.mark_run(k, "comparison")
    extra = ["--video", str(tmp_path / "v.mp4")] if command == "render" else []
    code, _, err = run_cli([command, str(k), *extra], capsys)
    line = _one_line(err)
    assert code == 2 and "is an mjtrack comparison directory" in line and str(k / "lookahead") in line, line


def test_a_target_that_appears_during_the_run_is_never_replaced(tmp_path, monkeypatch, capsys):
    out = tmp_path / "X"
    real = runner.run

    def run_then_user_writes(*a, **k):
        result = real(*a, **k)
        out.mkdir()
        (out / "user_file.txt").write_text("written meanwhile")
        return result

    monkeypatch.setattr(runner, "run", run_then_user_writes)
    code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", str(out), *SHORT], capsys)
    line = _one_line(err)
    assert code == EXIT_OUTPUT and "appeared" in line
    assert (out / "user_file.txt").read_text() == "written meanwhile" and len(list(out.iterdir())) == 1
    kept = Path(line.rsplit(" ", 1)[1])
    assert kept.parent == tmp_path and (kept / "summary.json").is_file() and rundir.is_run_dir(kept)


@pytest.mark.physics
def test_two_concurrent_runs_on_one_target_exactly_one_wins(tmp_path):
    out = tmp_path / "shared"
    cmd = [sys.executable, "-m", "mjtrack", "run", "hovercraft_unicycle", "--out", str(out), "--set", "duration=2",
           "--no-figures", "--quiet"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
             for _ in range(2)]
    done = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
    codes = sorted(c for c, _ in done)
    assert codes[0] == 0 and codes[1] in (2, EXIT_OUTPUT), done
    loser = [e for c, e in done if c != 0][0]
    assert "already exists" in loser or "appeared" in loser
    assert rundir.is_run_dir(out)


# --- 2. signals and temporaries -------------------------------------------------------------------


def _spawn(args, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "mjtrack", *args], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def _leftovers(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir())


@pytest.mark.physics
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_a_signal_while_simulating_cleans_up_and_exits_128_plus_n(tmp_path, sig):
    # 3000 s of simulation take about a minute: the signal lands while building or simulating.
    proc = _spawn(["run", "hovercraft_unicycle", "--out", "o", "--set", "duration=3000", "--quiet"], tmp_path)
    time.sleep(5.0)
    proc.send_signal(sig)
    code = proc.wait(timeout=60)
    err = proc.stderr.read()
    assert code == 128 + sig, err
    assert _one_line(err).startswith("mjtrack:")
    assert _leftovers(tmp_path) == []


def test_a_signal_while_writing_removes_the_temporary(tmp_path, monkeypatch, capsys):
    from mjtrack.support import _signals
    from mjtrack.outputs import summary

    def killed(*a, **k):
        raise _signals.Terminated(signal.SIGTERM)

    monkeypatch.setattr(summary, "write_summary", killed)
    code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", str(tmp_path / "o"), *SHORT], capsys)
    assert code == 143 and "SIGTERM" in _one_line(err)
    assert _leftovers(tmp_path) == []


def test_a_signal_while_rendering_leaves_no_video_and_no_temporary(tmp_path, monkeypatch, capsys):
    from mjtrack.support import _signals
    from mjtrack.outputs import video

    pytest.importorskip("mujoco")
    if video.gl_unavailable():
        pytest.skip(f"no offscreen GL here: {video.gl_unavailable()}")
    real, calls = video.FrameRenderer.render_gl, []

    def render_then_terminate(self, *a, **k):
        calls.append(1)
        if len(calls) == 3:
            os.kill(os.getpid(), signal.SIGTERM)  # a real signal, deferred by the render loop to a safe point
        return real(self, *a, **k)

    monkeypatch.setattr(video.FrameRenderer, "render_gl", render_then_terminate)
    out, clip = tmp_path / "o", tmp_path / "clip.mp4"
    code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", str(out), "--video", str(clip), "--size", "64x48",
                         "--fps", "10", "--set", "duration=2", "--no-figures"], capsys)
    assert code == 143 and "SIGTERM" in _one_line(err)
    assert not clip.exists()
    assert _leftovers(tmp_path) == ["o"]  # the run itself was published before rendering; no temporaries
    assert _signals._pending is None


@pytest.mark.parametrize("delay", [0.4, 0.5, 0.6, 0.7, 1.0, 1.3, 2.0])
def test_sigint_during_start_up_is_one_quiet_line(tmp_path, delay):
    # From 0.4 s on, the interpreter's own start-up is over and mjtrack is importing numpy, MuJoCo and
    # numba, or loading (or compiling) the law: each must end in one line and exit 130. Around 0.5 s
    # numba loads the cached law through LLVM's ctypes callbacks, where a raised KeyboardInterrupt
    # was swallowed and the run went on (exit 0, or -2 later); _signals.before_writing covers it.
    # 300 s of simulation take about 7 s warm, so every delay here lands inside the run (60 s did not
    # outlast 2 s once the law got faster, and the test skipped).
    # Exit 0 is a failure, never a skip: it is also what a swallowed interrupt gives.
    proc = _spawn(["run", "hovercraft_unicycle", "--out", "o", "--set", "duration=300", "--quiet"], tmp_path)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    code = proc.wait(timeout=60)
    err = proc.stderr.read()
    assert code == 130, err
    assert "Traceback" not in err and "Error" not in err and len(err.strip().splitlines()) == 1, err
    assert _leftovers(tmp_path) == []


def _user_run(tmp_path, target: str):
    """``mjtrack run`` of the look-ahead case under ctl_example's ``target``, which says IN_THE_LOOP on its
    stderr at its first step; returns the process, once it has."""
    text = (ROOT / "scenarios" / "hovercraft_unicycle_lookahead.toml").read_text()
    head, rest = text.split("[controller]", 1)
    (tmp_path / "user.toml").write_text(
        head + f'[controller]\ntype = "python"\ntarget = "ctl_example:{target}"\n[controller.params]\n'
        f'marker = "{IN_THE_LOOP}"\n\n' + rest[rest.index("[reference]"):])
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{ROOT / 'tests' / 'data'}"}
    proc = subprocess.Popen([sys.executable, "-m", "mjtrack", "run", "user.toml", "--out", "o", "--quiet",
                             "--set", "duration=3000"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    said = proc.stderr.readline()  # '' if it ended first
    assert said == f"controller: {IN_THE_LOOP}\n", said + proc.communicate()[1]  # relayed by mjtrack
    return proc


IN_THE_LOOP = "ctl_example: in the loop"


@pytest.mark.physics
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("target", ["Marker", "Sleeper"])
def test_a_signal_to_a_run_in_its_loop_ends_it(tmp_path, sig, target):
    # The signal lands once the run is in its loop, as a marker its controller writes at its first step
    # shows (no sleep that start-up might outlast): deferred there, it must be raised at the next safe
    # point. A handler that swallowed deferred signals would let the run finish: exit 0 fails this test.
    # Sleeper then blocks in compute for 60 s: the signal must stop it there, not after (it was ignored).
    proc = _user_run(tmp_path, target)
    t0 = time.monotonic()
    proc.send_signal(sig)
    code = proc.wait(timeout=60)
    err = proc.stderr.read()
    assert code == 128 + sig, err
    assert time.monotonic() - t0 < 20  # not the 60 s the controller sleeps
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert _leftovers(tmp_path) == ["user.toml"]


def test_stale_temporaries_of_a_killed_run_are_removed_by_their_mark(tmp_path, capsys):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    out = tmp_path / "o"
    stale = rundir.make_temp(out)
    files.write(stale, "log.csv", "half")  # through the one writer, as a killed run wrote it: listed in its mark
    rec = json.loads((stale / rundir.PARTIAL_MARK).read_text())
    (stale / rundir.PARTIAL_MARK).write_text(json.dumps({**rec, "pid": dead.pid}))
    alive = rundir.make_temp(out)  # this process is alive: not stale
    lookalike = tmp_path / f".o{rundir._TMP_INFIX}user"  # the right name, no mark: not ours
    lookalike.mkdir()
    (lookalike / "data").write_text("keep")
    assert main(["run", "hovercraft_unicycle", "--out", str(out), *SHORT]) == 0
    assert not stale.exists() and alive.exists() and (lookalike / "data").read_text() == "keep"


# --- 3. a run that MuJoCo reset is not "ok" --------------------------------------------------------


@pytest.mark.parametrize("overrides, text", [
    (["initial.yaw=1e308"], "QPOS"),
    (["controller.type=\"open-loop\"", "controller.commands=[1e308,1e308]"], "CTRL"),
])
def test_a_mujoco_warning_ends_the_run_as_diverged(tmp_path, monkeypatch, capsys, overrides, text):
    monkeypatch.chdir(tmp_path)
    if "open-loop" in overrides[0]:
        f = tmp_path / "ol.toml"
        body = (SCENARIOS / "hovercraft_unicycle.toml").read_text()
        body = body.split("[controller]")[0] + "[controller]\ntype = \"open-loop\"\ncommands = [1e308, 1e308]\n" + \
            "[reference]" + body.split("[reference]")[1]
        f.write_text(body)
        args = ["run", str(f), "--out", "o", *SHORT]
    else:
        args = ["run", "hovercraft_unicycle", "--out", "o", *SHORT, "--set", overrides[0]]
    code, _, err = run_cli(args, capsys)
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert code == 1 and summary["status"] == "diverged"
    assert "MuJoCo warned" in summary["message"] and text in summary["message"]
    assert summary["final"]["time"] < 0.01  # stopped at the warning, not after the reset
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


# --- 4. the remaining bad inputs: one line, exit 2, no output, before any simulation ---------------

BAD = [
    ("initial.angular_velocity=nan", "initial.angular_velocity", "finite"),
    ("initial.angular_velocity=inf", "initial.angular_velocity", "finite"),
    ("controller.model.mass_scale=nan", "controller.model.mass_scale", "positive"),
    ("controller.model.inertia_scale=inf", "controller.model.inertia_scale", "positive"),
    ("controller.model.damping_scale=1e300", "controller.model.damping_scale", "positive"),
    ("duration=1e12", "duration", "steps"),
    ("duration=1e7", "duration", "steps"),
    ("physics.timestep=1e-12", "duration", "steps"),
    ("output.log_rate=1000", "output.log_rate", "GiB"),
    ("reference={type=\"waypoints\",points=[[0,0],[1,1]],times=[0,1e-300]}", "reference.times", "interval"),
    ("reference={type=\"waypoints\",points=[[0,0],[1,1]],times=[0,1e300]}", "reference.times", "interval"),
    ("reference={type=\"helix\",radius=1.0,period=1e-300}", "reference.period", "period"),
    ("reference={type=\"lissajous\",amplitude=[1e300,1],frequency=[1,1]}", "reference", "below"),
    # values that pass "positive" and then overflowed (tracebacks before): issue 20's hostile pass
    ("controller.ke=1e-220", "controller.ke", "accepted magnitudes"),
    ("controller.ke=1e-160", "controller.ke", "accepted magnitudes"),
    ("controller.ke=1e300", "controller.ke", "accepted magnitudes"),
    ("controller.K_phi=1e200", "controller.K_phi", "accepted magnitudes"),
    ("controller.z2_weight=1e-150", "controller.z2_weight", "accepted magnitudes"),
    ("output.log_rate=1e-300", "output.log_rate", "too low"),
    ("controller.rate=1e-300", "controller.rate", "too low"),
    ("disturbance.input_delay=1e300", "disturbance.input_delay", "not shorter than the run"),
    ("disturbance.input_delay=300.0", "disturbance.input_delay", "no command would reach the actuators"),
]


@pytest.mark.parametrize("assignment, key, hint", BAD, ids=[b[0][:40] for b in BAD])
def test_bad_values_are_refused_before_simulating(tmp_path, capsys, never_simulate, assignment, key, hint):
    extra = ["--set", "duration=2e5"] if key == "output.log_rate" else []
    code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", str(tmp_path / "o"), *extra, "--set", assignment],
                        capsys)
    line = _one_line(err)
    assert code == 2 and key in line and hint in line, line
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("assignment, key", [
    ("controller.model.mass_scale=nan", "controller.model.mass_scale"),
    ("controller.model.added_mass_scale=nan", "controller.model.added_mass_scale"),
    ("controller.model.drag_scale=inf", "controller.model.drag_scale"),
])
def test_bad_auv_scales_name_their_key(tmp_path, capsys, never_simulate, assignment, key):
    code, _, err = run_cli(["run", "auv_helix", "--out", str(tmp_path / "o"), "--set", assignment], capsys)
    assert code == 2 and key in _one_line(err)


def test_a_long_run_with_a_modest_log_rate_is_accepted():
    from conftest import build

    # 1e8 steps: the log is sized by log_rate (1e4 rows), the reference checked on 1e6 points.
    setup = build("hovercraft_unicycle", "duration=1e5", "output.log_rate=0.1")
    assert round(setup.duration / setup.timestep) == 10**8 and setup.log_every == 10**4


@pytest.mark.parametrize("extra, key", [(["--speed", "inf"], "--speed"), (["--fps", "1e-300"], "--fps"),
                                        (["--speed", "1e-300"], "--speed")])
def test_video_option_ranges_are_checked_up_front(tmp_path, capsys, never_simulate, extra, key):
    code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", str(tmp_path / "o"), "--video",
                         str(tmp_path / "v.mp4"), *extra], capsys)
    assert code == 2 and key in _one_line(err)
    assert list(tmp_path.iterdir()) == []


def test_unreadable_scenario_file(tmp_path, monkeypatch, capsys):
    f = tmp_path / "s.toml"
    f.write_text((SCENARIOS / "hovercraft_unicycle.toml").read_text())
    from mjtrack.inputs import tomlfile

    def denied(path, *args, **kwargs):
        if Path(path) == f:
            raise PermissionError(13, "Permission denied", str(path))
        return open(path, *args, **kwargs)

    # As root a chmod 000 file is still readable, so the denial is simulated where the file is opened
    # (tomlfile.read_toml, the one reader of input files).
    monkeypatch.setattr(tomlfile, "open", denied, raising=False)
    code, _, err = run_cli(["run", str(f), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "Permission denied" in _one_line(err)


def test_a_utf8_byte_order_mark_is_accepted(tmp_path):
    f = tmp_path / "bom.toml"
    f.write_bytes(b"\xef\xbb\xbf" + (SCENARIOS / "hovercraft_unicycle.toml").read_bytes())
    assert main(["run", str(f), "--out", str(tmp_path / "o"), *SHORT]) == 0


@pytest.mark.physics
def test_an_invalid_mujoco_gl_breaks_only_rendering(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": "bogus"}
    py = [sys.executable, "-m", "mjtrack"]
    ok = subprocess.run([*py, "list"], capture_output=True, text=True, env=env)
    assert ok.returncode == 0 and "hovercraft_unicycle" in ok.stdout
    bad = subprocess.run([*py, "run", "hovercraft_unicycle", "--out", str(tmp_path / "o"), "--video",
                          str(tmp_path / "v.mp4"), "--set", "duration=0.2"], capture_output=True, text=True, env=env)
    assert bad.returncode == 2 and "MUJOCO_GL" in _one_line(bad.stderr) and "egl" in bad.stderr
    assert not (tmp_path / "o").exists()


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ok") / "r"
    assert main(["run", "hovercraft_unicycle", "--out", str(out), "--set", "duration=1", "--no-figures"]) == 0
    return out


def _damage(src: Path, dst: Path, name: str, content) -> Path:
    import shutil

    shutil.copytree(src, dst)
    p = dst / name
    if callable(content):
        content(p)
    else:
        p.write_bytes(content)
    rehash(dst, name)  # the manifest vouching for the damage, so that the reader meets it, not the edit's check
    return dst


DAMAGE = [
    ("log.csv", b"", "empty"),
    ("log.csv", b"t,x,y\n", "lacks the columns"),
    ("log.csv", None, "no rows"),  # header only, filled in below
    ("log.csv", b"\x00\xff garbage \x01\n1,2\n", "not a text file"),
    ("log.csv", "truncate", "malformed row"),
    ("log.csv", "wrongcols", "values per row"),
    ("summary.json", b"{not json", "not valid JSON"),
    ("summary.json", b"[1, 2]", "not a JSON object"),
    ("frames.npy", b"garbage", "not a readable array"),
]


@pytest.mark.parametrize("name, content, hint", DAMAGE, ids=[f"{d[0]}:{d[2]}" for d in DAMAGE])
@pytest.mark.parametrize("command", ["plot", "render"])
def test_a_damaged_run_directory_is_one_line(tmp_path, capsys, finished_run, name, content, hint, command):
    log = (finished_run / "log.csv").read_text().splitlines()
    if content is None:
        content = (log[0] + "\n").encode()
    elif content == "truncate":
        content = ("\n".join(log[:5]) + "\n" + log[5][: len(log[5]) // 2]).encode()
    elif content == "wrongcols":
        content = ("\n".join([log[0]] + [",".join(r.split(",")[:-1]) for r in log[1:]]) + "\n").encode()
    d = _damage(finished_run, tmp_path / "r", name, content)
    args = [command, str(d)] + (["--video", str(tmp_path / "v.mp4")] if command == "render" else [])
    code, _, err = run_cli(args, capsys)
    line = _one_line(err)
    assert code == 2 and name in line and hint in line, line
    assert not (tmp_path / "v.mp4").exists()


def test_plot_into_a_read_only_run_directory_is_one_line(tmp_path, capsys, finished_run, monkeypatch):
    import shutil

    from matplotlib.figure import Figure

    d = tmp_path / "r"
    shutil.copytree(finished_run, d)

    def denied(self, *a, **k):
        raise PermissionError(13, "Permission denied")

    # As root a chmod 555 directory is still writable, so the denial is simulated where figures are saved.
    monkeypatch.setattr(Figure, "savefig", denied)
    code, _, err = run_cli(["plot", str(d)], capsys)
    assert code == 2 and "Permission denied" in _one_line(err)


def test_plot_never_overwrites_figures_in_an_unmarked_directory(tmp_path, capsys, finished_run):
    import shutil

    d = tmp_path / "looks_like_a_run"
    shutil.copytree(finished_run, d)
    (d / rundir.RUN_MARK).unlink()
    (d / "figures").mkdir()
    (d / "figures" / "figure1_xy.png").write_bytes(b"the user's own figure")
    code, _, err = run_cli(["plot", str(d)], capsys)
    assert code == 2 and "refusing" in _one_line(err)
    assert (d / "figures" / "figure1_xy.png").read_bytes() == b"the user's own figure"
    assert main(["plot", str(finished_run)]) == 0  # a marked run is redrawn in place


# --- 5. consistency -------------------------------------------------------------------------------


def test_a_relative_vehicle_path_is_the_scenario_files_and_replays_from_anywhere(tmp_path, monkeypatch):
    proj = tmp_path / "proj"
    (proj / "mjcf").mkdir(parents=True)
    models = ROOT / "models"
    for f in ("hovercraft.xml", "hovercraft_scene.xml"):
        (proj / "mjcf" / f).write_text((models / f).read_text())
    body = (SCENARIOS / "hovercraft_unicycle.toml").read_text().replace('vehicle = "hovercraft"',
                                                                       'vehicle = "mjcf/hovercraft_scene.xml"')
    (proj / "s.toml").write_text(body)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert main(["run", str(proj / "s.toml"), "--out", "r", *SHORT]) == 0
    import tomllib

    recorded = tomllib.loads((elsewhere / "r" / "scenario.toml").read_text())["vehicle"]
    assert recorded == str(proj / "mjcf" / "hovercraft_scene.xml")


def test_overrides_with_any_value_round_trip(tmp_path):
    import tomllib

    out = tmp_path / "r"
    weird = 'multi\nline "quoted" \\ value'
    assert main(["run", "hovercraft_unicycle", "--out", str(out), *SHORT, "--set",
                 "description=" + json.dumps(weird)]) == 0
    assert tomllib.loads((out / "scenario.toml").read_text())["description"] == weird
    from mjtrack.inputs import scenario

    setup = scenario.build(scenario.load(out / "scenario.toml"))
    assert setup.description == weird and setup.duration == 0.3


def test_a_missing_models_directory_is_named(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MJTRACK_MODELS": "/nonexistent"}
    proc = subprocess.run([sys.executable, "-m", "mjtrack", "run", "hovercraft_unicycle", "--out",
                           str(tmp_path / "o")], capture_output=True, text=True, env=env)
    assert proc.returncode == 2 and "/nonexistent" in _one_line(proc.stderr) and "MJTRACK_MODELS" in proc.stderr


def test_list_reports_a_bad_file_and_goes_on(tmp_path):
    d = tmp_path / "sc"
    d.mkdir()
    for name in ("a_good", "z_good"):
        (d / f"{name}.toml").write_text((SCENARIOS / "hovercraft_unicycle.toml").read_text())
    (d / "m_bad.toml").write_text("name = [\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MJTRACK_SCENARIOS": str(d), "MJTRACK_CAMPAIGNS": str(tmp_path)}
    proc = subprocess.run([sys.executable, "-m", "mjtrack", "list"], capture_output=True, text=True, env=env)
    names = [line.split()[0] for line in proc.stdout.splitlines()]
    assert names == ["a_good", "m_bad", "z_good"] and "invalid" in proc.stdout
    assert proc.returncode == 2 and "1 of 3" in proc.stderr


# --- 6. a divergence names its real cause; a step too slow is caught first ---------------------------


def test_sampled_blow_up_is_told_from_a_rank_loss(tmp_path, capsys):
    from conftest import simulate

    # auv_helix_paper with k_e = 0.1 and c = 1: the phi-z2 loop is too fast for a 5 ms hold.
    blow = simulate("auv_helix_paper", "controller.ke=0.1", "controller.z2_weight=1.0", "duration=5")
    assert blow.status == "diverged" and "sampled loop blew up" in blow.message
    # Magnus lift with delta1 = -0.05: B goes singular while the loop is well-behaved (paper-notes A6).
    rank = simulate("auv_setpoint", "controller.delta=[-0.05,0,0]", "duration=60")
    assert "Assumption 2 fails" in rank.message and "sampled loop blew up" not in rank.message


def test_a_too_long_control_period_warns_and_strict_refuses(tmp_path, capsys, never_simulate):
    args = ["run", "auv_helix_paper", "--out", str(tmp_path / "o"), "--set", "controller.ke=0.1", "--set",
            "controller.z2_weight=1.0", "--strict"]
    code, _, err = run_cli(args, capsys)
    line = _one_line(err)
    assert code == 2 and "physics.timestep" in line and "control period" in line


def test_the_sampling_estimate_is_recorded(tmp_path):
    out = tmp_path / "o"
    assert main(["run", "hovercraft_unicycle", "--out", str(out), *SHORT]) == 0
    est = json.loads((out / "summary.json").read_text())["sampling_estimate"]
    # the one-step map's verdict (issue 42): the paper's hovercraft holds at 1 ms, its radius 0.9999094 a step
    # (its slowest mode, 0.09 /s); 2e-5 is a fifth of the radius's distance to 1, far over round-off (1e-10)
    assert est["diverges"] is False and est["spectral_radius"] == pytest.approx(0.99991, abs=2e-5), est
    from conftest import build
    from mjtrack.verdict.analysis import continuous_estimate

    est = continuous_estimate(build("hovercraft_unicycle"))  # the continuous loop's rate, computed on demand
    # The fastest mode of the paper's gains in Section 5's form is the z2 loop with the yaw damping that
    # form keeps, (K_z2 + d_w) / J = 2.41 / 0.047 = 51.3 /s (Section 3's form, standing in before issue 20,
    # gave K_z2 / J = 42.6 /s).
    assert est["fastest_rate_per_s"] == pytest.approx((2.0 + 0.41) / 0.047, rel=0.01)
    assert est["rate_times_period"] == pytest.approx(est["fastest_rate_per_s"] * 1e-3)


# --- any float in any numeric key: it validates, or it is a ConfigError naming the key ------------------

NUMERIC_KEYS = ("duration", "physics.timestep", "controller.ke", "controller.K_phi", "controller.K_z2",
                "controller.z2_weight", "controller.phi_weight", "controller.rate", "controller.delta",
                "initial.yaw", "initial.angular_velocity", "initial.position", "initial.velocity",
                "output.log_rate", "limits.max_position_error", "disturbance.input_delay",
                "disturbance.sensor_noise.position", "reference.radius", "reference.period",
                "controller.model.mass_scale", "controller.model.damping_scale")


@pytest.mark.physics
def test_any_float_in_any_numeric_key_validates_or_names_the_key():
    # Hypothesis draws floats across every magnitude (subnormals, 1e308, negatives) into each key of the
    # paper's case, as a vector key's first component. Hand-picked bad values missed the overflow class
    # (k_e = 1e300, log_rate = 1e-300); nothing here may raise anything but a ConfigError naming the key.
    hypothesis = pytest.importorskip("hypothesis")
    from hypothesis import strategies as st

    from mjtrack.inputs import scenario
    from mjtrack.errors import ConfigError

    base = scenario.load(SCENARIOS / "hovercraft_unicycle.toml")
    base["reference"] = {"type": "helix", "radius": 1.0, "period": 60.0}

    @hypothesis.settings(max_examples=300, deadline=None, derandomize=True, database=None)
    @hypothesis.given(key=st.sampled_from(NUMERIC_KEYS), x=st.floats(allow_nan=False, allow_infinity=False))
    def check(key, x):
        raw = scenario.copy.deepcopy(base)
        current = scenario.get_path(raw, key)
        value = [x, *current[1:]] if isinstance(current, list) else x
        scenario.set_path(raw, key, value)
        try:
            setup = scenario.build(raw)
        except ConfigError as exc:  # it names the key at fault (another key, if x made that one invalid)
            assert exc.key and str(exc).startswith(exc.key) and "\n" not in str(exc), (key, x, str(exc))
            return
        assert setup.duration > 0

    check()
