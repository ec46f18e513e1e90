"""The command line end to end: outputs, exit codes, and one-line errors for bad input."""

import json
import re
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from mjtrack.cli import main

from conftest import ROOT, SCENARIOS, run_cli

SUMMARY_KEYS = {
    "scenario", "vehicle", "plant", "status", "message", "duration_s", "steps", "wall_time_s", "compile_time_s", "compiled",
    "isolation",
    # why it ended and the facts behind it, the message made from them (mjtrack.sim.outcome)
    "outcome",
    "final_position_error_m", "final_is_last_valid_step", "mean_position_error_last_10pct_m", "max_position_error_m", "final",
    "max_abs_u1", "max_abs_u2", "min_sigma_B", "sampling_estimate",
    # Theorem 1's verdict on the run (mjtrack.verdict.theorem1)
    "theorem1",
    # each [requirements] formula's robustness (mjtrack.verdict.requirements); {} when there are none
    "requirements",
    # why each undecided requirement (robustness None) is undecided; {} when none is
    "requirements_undecided",
    # what made it: versions, commit, machine, command, start time, input files' SHA-256 (mjtrack.inputs.provenance)
    "provenance",
}


def test_run_writes_summary_log_and_figures(tmp_path, capsys):
    out = tmp_path / "h1"
    code, stdout, _ = run_cli(["run", str(SCENARIOS / "hovercraft_unicycle.toml"), "--out", str(out),
                            "--set", "duration=2", "--set", "output.log_rate=100"], capsys)
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) == SUMMARY_KEYS
    assert set(summary["final"]) == {"time", "position", "yaw", "body_velocity", "angular_velocity"}
    assert summary["status"] == "ok" and summary["steps"] == 2000 and summary["plant"] == "mujoco"
    assert summary["final"]["time"] == pytest.approx(2.0)
    header = (out / "log.csv").read_text().splitlines()[0].split(",")
    for col in ("t", "x", "y", "x_d", "y_d", "e_x", "e_y", "u", "v", "r", "u1", "u2_0", "ctrl_fan_s",
                "ctrl_fan_p", "V3", "sigma_min_B"):
        assert col in header
    assert len((out / "log.csv").read_text().splitlines()) == 1 + 201
    # log.csv's units and frames, beside it: every column, and the error said to be in the body frame
    columns = json.loads((out / "log.columns.json").read_text())
    assert list(columns) == header and all(columns[c]["unit"] and columns[c]["meaning"] for c in header)
    assert columns["e_x"]["unit"] == "m" and "BODY frame" in columns["e_x"]["meaning"]
    assert columns["t"]["unit"] == "s" and columns["r"]["unit"] == "rad/s" and columns["u2_0"]["unit"] == "N m"
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["figure1_xy.png", "figure2_states.png",
                                                                  "theorem1.png"]
    assert (out / "figures" / "figure1_xy.png").read_bytes()[:4] == b"\x89PNG"
    assert "final error" in stdout
    t1 = summary["theorem1"]  # each check apart, with its margin, and the plant it is about
    assert {"epsilon_m", "lambda_per_s", "plant", "error_bound", "decay", "bounded", "holds", "envelope_ratio",
            "vacuous"} <= set(t1)
    assert {"holds", "margin_min"} <= set(t1["error_bound"])
    assert {"holds", "margin_min", "lambda_measured_per_s"} <= set(t1["decay"])
    assert t1["plant"] == "mujoco" and t1["holds"] is True and t1["bounded"] is True
    assert "Theorem 1 on mujoco (sampled loop): holds - error bound holds (margin" in stdout
    # summary.json agrees with the log it sits beside.
    rows = np.loadtxt(out / "log.csv", delimiter=",", skiprows=1)
    assert summary["final_position_error_m"] == pytest.approx(np.hypot(*rows[-1, [header.index("e_x"), header.index("e_y")]]))


def test_plot_redraws_from_the_log(tmp_path, capsys):
    out = tmp_path / "h"
    assert main(["run", "hovercraft_unicycle", "--out", str(out), "--set", "duration=1", "--no-figures"]) == 0
    assert not (out / "figures").exists()
    code, stdout, _ = run_cli(["plot", str(out)], capsys)
    assert code == 0 and (out / "figures" / "figure2_states.png").is_file()


def test_existing_out_is_refused_without_force(tmp_path, capsys):
    out = tmp_path / "h"
    assert main(["run", "hovercraft_unicycle", "--out", str(out), "--set", "duration=0.5", "--no-figures"]) == 0
    code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", str(out), "--set", "duration=0.5"], capsys)
    assert code == 2 and "--force" in err
    assert main(["run", "hovercraft_unicycle", "--out", str(out), "--set", "duration=0.7", "--no-figures",
                 "--force"]) == 0
    assert json.loads((out / "summary.json").read_text())["steps"] == 700


def test_ode_plant_from_the_cli(tmp_path):
    out = tmp_path / "ode"
    assert main(["run", "hovercraft_unicycle", "--out", str(out), "--plant", "ode", "--set", "duration=0.5",
                 "--no-figures"]) == 0
    assert json.loads((out / "summary.json").read_text())["plant"] == "ode"


def test_diverged_run_exits_1_and_still_writes(tmp_path, capsys):
    out = tmp_path / "d"
    code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", str(out), "--set", "limits.max_position_error=0.5",
                         "--no-figures"], capsys)
    assert code == 1 and "max_position_error" in err
    assert json.loads((out / "summary.json").read_text())["status"] == "diverged"


def test_list_shows_every_shipped_scenario_and_campaign(capsys):
    code, stdout, _ = run_cli(["list"], capsys)
    assert code == 0
    lines = stdout.splitlines()
    tags = ("[campaign]", "[falsify]", "[margins]")
    names = [line.split()[0] for line in lines if not any(t in line for t in tags)]
    assert names == sorted(p.stem for p in SCENARIOS.glob("*.toml"))
    campaigns = [line.split()[0] for line in lines if any(t in line for t in tags)]
    assert campaigns == sorted(p.stem for p in (ROOT / "campaigns").glob("*.toml")) and campaigns
    falsifications = [line.split()[0] for line in lines if "[falsify]" in line]
    assert falsifications == sorted(p.stem for p in (ROOT / "campaigns").glob("*falsify*.toml")) and falsifications
    margins = [line.split()[0] for line in lines if "[margins]" in line]
    assert margins == sorted(p.stem for p in (ROOT / "campaigns").glob("*margins*.toml")) and margins
    assert all(len(line.split(maxsplit=1)) == 2 for line in lines)  # each has a description


BAD = [
    (["--set", "controller.bogus=1"], "controller.bogus", "accepted"),
    (["--set", "bogus=1"], "bogus", "accepted"),
    (["--set", "controller.ke=-1"], "controller.ke", "positive"),
    (["--set", "controller.ke=\"fast\""], "controller.ke", "number"),
    (["--set", "controller.K_phi=[[1,2],[2,1]]"], "controller.K_phi", "positive definite"),
    (["--set", "controller.K_phi=[[1,0.5],[0,1]]"], "controller.K_phi", "symmetric"),
    (["--set", "controller.K_z2=[1,1]"], "controller.K_z2", "1x1"),
    (["--set", "controller.delta=[0,0]"], "controller.delta", "singular"),
    (["--set", "controller.delta=[1]"], "controller.delta", "2 numbers"),
    (["--set", "controller.type=pid"], "controller.type", "aguiar-hespanha"),
    (["--set", "initial.position=[1,2,3]"], "initial.position", "2 numbers"),
    (["--set", "initial.euler=[0,0,0]"], "initial.euler", "yaw"),
    (["--set", "physics.integrator=leapfrog"], "physics.integrator", "rk4"),
    (["--set", "physics.timestep=0"], "physics.timestep", "positive"),
    (["--set", "controller.rate=300"], "controller.rate", "whole number"),
    (["--set", "reference.type=spiral"], "reference.type", "unicycle"),
    (["--set", "reference.speed=[1]"], "reference.speed", "number"),
    (["--set", "vehicle=\"zeppelin\""], "vehicle", "hovercraft"),
    (["--set", "duration=-3"], "duration", "positive"),
    (["--set", "controller.model.mass_scale=0"], "controller.model.mass_scale", "positive"),
    (["--set", "controller.synthesis.epsilon=0.1"], "controller.ke", "synthesis"),
    (["--set", "controller.commands=[1,1]"], "controller.commands", "open-loop"),
    (["--set", "nonsense"], "--set", "key.path=value"),
    (["--plant", "bullet"], "plant", "mujoco"),
]


@pytest.mark.parametrize("extra, key, hint", BAD, ids=[b[1] + ":" + b[2] for b in BAD])
def test_bad_input_is_one_line_exit_2_and_no_output(tmp_path, capsys, extra, key, hint):
    out = tmp_path / "never"
    code, stdout, err = run_cli(["run", str(SCENARIOS / "hovercraft_unicycle.toml"), "--out", str(out), *extra], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert key in lines[0] and hint in lines[0], lines[0]
    assert "Traceback" not in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("text, key", [
    ("name = 'x'\nvehicle = 'hovercraft'\nduration = [\n", "not valid TOML"),
    ("vehicle = 'hovercraft'\nduration = 1.0\n", "name: is required"),
    ("name = 'x'\nvehicle = 'hovercraft'\nduration = 1.0\n[controller]\ntype = 'aguiar-hespanha'\n", "reference.type: is required"),
])
def test_malformed_scenario_files(tmp_path, capsys, text, key):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    code, _, err = run_cli(["run", str(f), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and key in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_missing_scenario_file(tmp_path, capsys):
    code, _, err = run_cli(["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "no such file" in err


def test_compiling_is_timed_apart_from_the_simulation(tmp_path, monkeypatch, capsys):
    from mjtrack.sim import runner

    real = runner.compile_loop

    from numba.core import event

    def slow(fn, args):  # a compile of a known 0.5 s, as a cold cache would take (a minute, really)
        with event.trigger_event("numba:compile"):  # what numba broadcasts around a compile it could not load
            time.sleep(0.5)
        seconds, _ = real(fn, args)
        return seconds + 0.5, True

    monkeypatch.setattr(runner, "compile_loop", slow)
    code, out, _ = run_cli(["run", "hovercraft_unicycle", "--out", str(tmp_path / "r"), "--set", "duration=0.2",
                            "--no-figures"], capsys)
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert code == 0 and summary["compile_time_s"] >= 0.5 and summary["compiled"] is True
    assert summary["wall_time_s"] < 0.5  # 200 steps take milliseconds; the compile is not in them
    line = out.splitlines()[0]
    said = re.search(r"steps; ([\d.]+) s in all: (.*) -> ", line)
    parts = {}
    for s, what in re.findall(r"([\d.]+) s ([A-Za-z ]+?)(?:,| \(|$)", said.group(2)):
        parts[what] = parts.get(what, 0.0) + float(s)  # the estimate's run-ahead and the run may each compile the loop
    assert parts["compiling the loop"] >= 0.5 and {"importing", "building", "simulating"} <= set(parts), line
    # every second is accounted for: the parts, each rounded to 0.1 s, sum to the whole
    assert abs(sum(parts.values()) - float(said.group(1))) <= 0.05 * (len(parts) + 1), line


def test_phases_count_numbas_compiles_and_not_its_cache_loads():
    from numba.core import event

    from mjtrack.support.phases import Phases

    ph = Phases()
    with ph.phase("building", compiles="the law"):
        with event.trigger_event("numba:compile"):  # a compile, with a nested one inside (counted once)
            with event.trigger_event("numba:compile"):
                time.sleep(0.2)
    with ph.phase("simulating", compiles="the loop"):
        with event.trigger_event("numba:compiler_lock"):  # the lock a load from numba's cache takes too
            time.sleep(0.2)
    line = ph.sentence()
    assert "s compiling the law" in line and "compiling the loop" not in line, line
    assert 0.2 <= ph.spent["building"][1] < 0.3 and ph.spent["simulating"][1] == 0.0


def test_a_phase_entered_twice_adds_to_itself():
    # mjtrack run's "building" is entered before and after the sampling estimate: the second replaced the first,
    # and the scenario's build (the law's compile on a cold cache) fell into "other"
    from numba.core import event

    from mjtrack.support.phases import Phases

    ph = Phases()
    for _ in range(2):
        with ph.phase("building", compiles="the law"):
            with event.trigger_event("numba:compile"):
                time.sleep(0.1)
            time.sleep(0.1)
    seconds, compiling, _ = ph.spent["building"]
    assert 0.4 <= seconds < 0.6 and 0.2 <= compiling < 0.3, ph.spent


def test_compile_targets_one_shipped_scenario_per_vehicle_and_controller():
    import tomllib

    from mjtrack.sim import precompile

    pairs = {(t["vehicle"], t["controller"]["type"]) for t in
             (tomllib.loads(f.read_text()) for f in SCENARIOS.glob("*.toml"))}
    chosen = [tomllib.loads(f.read_text()) for f in precompile.targets()]
    assert sorted((t["vehicle"], t["controller"]["type"]) for t in chosen) == sorted(pairs)


@pytest.mark.physics
def test_compile_runs_each_named_scenario_in_a_process_of_its_own():
    # Two targets in two spawned processes; each line names its scenario as it ends (the law's on two plants).
    # A command of its own: multiprocessing's spawn leaves its resource tracker running until the caller exits.
    proc = subprocess.run([sys.executable, "-m", "mjtrack", "compile", "hovercraft_unicycle",
                           "hovercraft_unicycle_lookahead", "--jobs", "2"], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    code, out = proc.returncode, proc.stdout
    lines = out.splitlines()
    assert code == 0 and len(lines) == 4, out + proc.stderr
    assert sorted(line.split(":")[0].strip() for line in lines[1:3]) == ["hovercraft_unicycle",
                                                                         "hovercraft_unicycle_lookahead"]
    assert lines[-1].startswith("compiled for 2 scenarios in ")


@pytest.mark.parametrize("argv, text", [
    (["compile", "--jobs", "0"], "mjtrack: error: --jobs: expected a positive number of processes, got 0"),
    (["compile", "hovercraft_unicycle", "nosuch"], "mjtrack: error: scenario: no such file: nosuch"),
])
def test_compile_refuses_bad_input_in_one_line_before_starting(capsys, argv, text):
    code, out, err = run_cli(argv, capsys)
    assert code == 2 and err.strip() == text and out == ""


def test_list_reads_names_and_descriptions_and_never_compiles(tmp_path):
    # On an empty cache a list that built any scenario would compile its law (minutes, issue 22) and
    # leave numba's index files behind; reading names and descriptions leaves none.
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(PYTHONPATH=str(ROOT), XDG_CACHE_HOME=str(tmp_path))
    proc = subprocess.run([sys.executable, "-m", "mjtrack", "list"], capture_output=True, text=True, env=env)
    assert proc.returncode == 0 and "hover_falsify_mismatch" in proc.stdout
    assert not list(tmp_path.rglob("*.nbi"))
    # nor imports what a build needs: the import of numpy, MuJoCo and numba alone is most of a second
    code = "import sys; from mjtrack.cli import main; main(['list']); print(sorted({'numpy', 'mujoco', 'numba'} & set(sys.modules)))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert proc.returncode == 0 and proc.stdout.splitlines()[-1] == "[]", proc.stderr


def test_console_script_and_module_entry_point(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-m", "mjtrack", "list"], capture_output=True, text=True, env=env)
    assert proc.returncode == 0 and "hovercraft_unicycle" in proc.stdout
    proc = subprocess.run([sys.executable, "-m", "mjtrack", "run", "nope.toml", "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, env=env)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr


def test_control_rate_holds_the_input_between_updates(tmp_path):
    # controller.rate = 100 Hz with a 1 ms step: u changes only every 10th step (zero-order hold).
    out = tmp_path / "zoh"
    assert main(["run", "hovercraft_unicycle", "--out", str(out), "--set", "duration=0.2", "--set",
                 "controller.rate=100", "--set", "output.log_rate=1000", "--no-figures"]) == 0
    rows = np.loadtxt(out / "log.csv", delimiter=",", skiprows=1)
    header = (out / "log.csv").read_text().splitlines()[0].split(",")
    u1 = rows[:, header.index("u1")]
    changes = np.flatnonzero(np.diff(u1) != 0) + 1
    assert len(changes) > 5 and set(changes % 10) == {0}


def test_plot_draws_figures_3_and_4_for_the_auv(tmp_path):
    out = tmp_path / "a"
    assert main(["run", "auv_helix", "--out", str(out), "--set", "duration=2", "--no-figures"]) == 0
    assert main(["plot", str(out)]) == 0
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["figure3_trajectory.png", "figure4_states.png",
                                                                  "theorem1.png"]
    summary = json.loads((out / "summary.json").read_text())
    assert {"max_abs_roll_deg", "max_abs_pitch_deg"} <= set(summary) and "euler_rpy" in summary["final"]


def test_version_names_the_release_and_the_checkouts_commit():
    import mjtrack

    out = subprocess.run([sys.executable, "-m", "mjtrack", "--version"], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0 and out.stderr == "", out
    assert out.stdout.startswith(f"mjtrack {mjtrack.__version__}"), out.stdout
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True)
    if head.returncode == 0:  # a checkout (CI's clone is one); an installed wheel has no commit to name
        assert f"(git {head.stdout.strip()[:12]}" in out.stdout, out.stdout


@pytest.mark.parametrize("argv, small", [(["list"], False), (["list"], True), (["--version"], True)])
def test_a_reader_that_goes_away_is_not_a_traceback(tmp_path, argv, small):
    # `mjtrack list | head -1` ended in a BrokenPipeError traceback. An output larger than the pipe's
    # buffer meets the closed pipe inside print; a small one only when it is flushed, which must happen
    # before the interpreter exits (there, Python reports "Exception ignored" and exits 120).
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # a pipe then buffers, as for users
    if small:
        (tmp_path / "s").mkdir()
        (tmp_path / "c").mkdir()
        (tmp_path / "s" / "one.toml").write_text((SCENARIOS / "hovercraft_unicycle.toml").read_text())
        env.update(MJTRACK_SCENARIOS=str(tmp_path / "s"), MJTRACK_CAMPAIGNS=str(tmp_path / "c"))
    proc = subprocess.Popen([sys.executable, "-m", "mjtrack", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, cwd=ROOT, env=env)
    proc.stdout.close()  # before the child has written anything: its first write meets a closed pipe
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 128 + signal.SIGPIPE and err == "", err


def test_figure_2_traces_the_error_norm_and_keeps_a_start_spike_off_scale():
    # Fig. 2's omega spike at t = 0 squashed panel (a), and ||e|| (the headline number) was not drawn.
    from mjtrack.outputs.figures import Log, figure2

    t = np.linspace(0.0, 20.0, 201)
    cols = ["t", "u", "v", "r", "e_x", "e_y", "yaw", "xdot_d", "ydot_d"]
    data = np.column_stack([t, 0.2 * (1 - np.exp(-t)), -0.01 * t / 20, np.where(t < 0.3, 2.0, 0.05),
                            -0.4 + 0 * t, 0.3 + 0 * t, 0.1 * t, 0.2 + 0 * t, 0 * t])
    fig = figure2(Log(cols, data), "synthetic")
    a, b = fig.axes
    assert a.get_ylim()[1] < 0.5  # the spike of 2.0 runs off the top; the settled traces fill the panel
    assert any("off scale" in txt.get_text() for txt in a.texts)
    norm = [ln for ln in b.get_lines() if "p - p_d" in ln.get_label()]
    assert len(norm) == 1 and np.allclose(norm[0].get_ydata(), 0.5)


@pytest.mark.physics
@pytest.mark.parametrize("closed", ["1", "2"])
def test_a_closed_stdout_or_stderr_does_not_fail_an_ok_run(tmp_path, closed):
    # `mjtrack run ... >&-` exited 1 with a traceback: Python gives sys.stdout = None for a closed descriptor.
    import subprocess
    import sys

    got = subprocess.run(f'"{sys.executable}" -m mjtrack run hovercraft_unicycle --out "{tmp_path / "o"}" '
                         f'--set duration=0.2 --quiet {closed}>&-', shell=True, capture_output=True, text=True,
                         timeout=600)
    assert got.returncode == 0, got.stderr
    assert "Traceback" not in got.stderr and (tmp_path / "o" / "summary.json").is_file()
