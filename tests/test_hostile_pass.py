"""The fresh hostile pass's findings on issue 39's classes (F-numbers of the closing note), each failing before."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, run_cli
from test_isolation import _scenario

DATA = ROOT / "tests" / "data"
ENV = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{DATA}"}


def _mjtrack(args: str, tmp_path: Path, env=ENV) -> subprocess.CompletedProcess:
    return subprocess.run(f'"{sys.executable}" -m mjtrack {args}', shell=True, capture_output=True, text=True,
                          cwd=tmp_path, env=env, timeout=900)


@pytest.mark.physics
@pytest.mark.parametrize("target, code, says", [
    ("ReturnsSystemExit", 1, "SystemExit"),  # F6: rc 0 and no word
    ("ReturnsHuge", 1, "OverflowError"),  # F7: a traceback
    ("KeyboardInInit", 2, "KeyboardInterrupt"),  # F11: rc 130, "interrupted"
])
def test_a_trusted_controllers_own_exit_or_overflow_is_one_line(tmp_path, target, code, says):
    path = _scenario(tmp_path / "s.toml", f"ctl_hostile_none:{target}", isolation="none")
    got = _mjtrack(f'run "{path}" --out o --set duration=0.2', tmp_path)
    assert got.returncode == code and says in got.stderr, got.stderr
    assert "Traceback" not in got.stderr and len(got.stderr.strip().splitlines()) == 1, got.stderr


@pytest.mark.physics
def test_a_controller_whose_child_dies_before_its_first_row_is_an_error_row_in_a_campaign(tmp_path):
    # F8: an IndexError row ("index -1 is out of bounds ... at worker.py") instead of the child's end.
    from mjtrack.studies import campaign
    from mjtrack.studies.campaign import worker

    scen = _scenario(tmp_path / "user.toml", "ctl_hostile:ExitsInReset")
    (tmp_path / "c.toml").write_text(f'name = "c"\nscenario = "{scen}"\nsamples = 1\nseed = 1\n[set]\nduration = 0.2\n'
                                     '[vary]\n"initial.yaw" = { uniform = [-1.0, 1.0] }\n')
    sys.path.insert(0, str(DATA))
    try:
        out = worker.run_sample(campaign.load(tmp_path / "c.toml"), 0)
    finally:
        sys.path.remove(str(DATA))
    assert out.row["status"] == "error" and "exit code 7" in out.row["message"]
    assert out.trace is not None and out.trace.shape[0] == 3  # (t, ||e||, V3) of the start, which the parent logged


@pytest.mark.parametrize("redirect", ["> /dev/full", "2>&-", ">&- 2>&-"])
def test_a_stream_no_one_can_read_changes_no_exit_code(tmp_path, redirect):
    # F18: > /dev/full was an ENOSPC traceback and rc 1; F19: bad input with stderr closed exited 1, not 2.
    got = _mjtrack(f"run hovercraft_unicycle --out o --set duration=abc {redirect}", tmp_path)
    assert got.returncode == 2, got.stderr
    listed = _mjtrack(f"list {redirect}", tmp_path)
    assert listed.returncode == 0 and "Traceback" not in listed.stderr, listed.stderr


@pytest.mark.parametrize("setting, key", [
    ("reference.turn_rate=1e308", "reference"),  # F25: a numpy warning printed before the error
    ("controller.rate=1e-6", "controller.rate"),  # F23: a control period longer than the run (the gym env hung)
    ('requirements.r="__import__(\'os\').system(\'touch x\')"', "requirements.r"),  # F24: antlr's lines first
])
def test_a_bad_value_is_exactly_one_line(tmp_path, capsys, setting, key):
    code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", str(tmp_path / "o"), "--set", setting], capsys)
    assert code == 2 and err.startswith(f"mjtrack: error: {key}:") and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists() and not (tmp_path / "x").exists()


@pytest.mark.parametrize("out", ["/proc/mjtrack-x", "/sys/mjtrack-x"])
def test_an_out_where_nothing_can_be_made_is_refused_before_the_run(tmp_path, capsys, out):
    # F16: root's os.access says yes on /proc; the run simulated, then a traceback.
    code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", out, "--set", "duration=0.2"], capsys)
    assert code == 2 and err.startswith("mjtrack: error: --out: cannot create") and err.count("\n") == 1, err


@pytest.mark.parametrize("workers", ["0", "257", "1" + "0" * 400])
def test_a_worker_count_out_of_range_is_refused(tmp_path, capsys, workers):
    # F21: 10^400 workers were accepted and written into campaign.json
    (tmp_path / "c.toml").write_text('name = "c"\nscenario = "hovercraft_unicycle"\nsamples = 1\nseed = 1\n'
                                     '[set]\nduration = 0.2\n[vary]\n"initial.yaw" = { uniform = [-1.0, 1.0] }\n')
    code, _, err = run_cli(["campaign", str(tmp_path / "c.toml"), "--out", str(tmp_path / "o"), "--workers", workers],
                           capsys)
    assert code == 2 and "--workers: expected a whole number in [1, 256]" in err, err


@pytest.mark.parametrize("damage", ["truncated", "not ours"])
def test_a_damaged_generated_module_costs_a_private_copy_not_the_run(tmp_path, damage):
    # F14: a truncated copy of the specialised law refused every run (rc 2, "mjtrack did not write it").
    from mjtrack.support import _jit

    cache = tmp_path / "cache"
    import shutil

    shutil.copytree(_jit.CACHE_DIR / "specialised", cache / "specialised")
    for f in (cache / "specialised").glob("*.py"):
        f.write_text(f.read_text()[:10] if damage == "truncated" else "# a file of the user's\n")
    env = {**ENV, "NUMBA_CACHE_DIR": str(cache)}
    code = ("import mjtrack.support._jit as j, pathlib; from mjtrack import vehicles; from mjtrack.support import specialise; "
            "v = vehicles.load('models/hovercraft.xml').model; "
            "m = specialise.for_vehicle(specialise.KERNEL, v); print(pathlib.Path(m.__file__).parent)")
    got = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert got.returncode == 0, got.stderr
    lines = got.stderr.splitlines()
    assert len(lines) == 1 and "compiling from a private copy" in lines[0], got.stderr
    assert not got.stdout.strip().startswith(str(cache))  # the user's file is left as it was, unreplaced
    assert all(f.read_text() in ("# a file of the user's\n",) or len(f.read_text()) == 10
               for f in (cache / "specialised").glob("*.py"))


@pytest.mark.physics
def test_a_controller_whose_getattr_raises_systemexit_runs_as_one_without_the_optional_methods(tmp_path):
    # F6: rc 0 and no word: mjtrack's look for check() raised the controller's SystemExit out of the command
    path = _scenario(tmp_path / "s.toml", "ctl_hostile_none:GetattrExits", isolation="none")
    got = _mjtrack(f'run "{path}" --out o --set duration=0.2', tmp_path)
    assert got.returncode == 0 and ": ok - " in got.stdout and got.stderr == "", got.stderr


def test_an_error_raised_from_none_out_of_an_interrupt_is_not_the_interrupt():
    # F11's other half: `raise ConfigError(...) from None` in a handler of a controller's own KeyboardInterrupt
    # said "not caused by it"; reading its __context__ anyway made any later check call it the user's Ctrl-C.
    from mjtrack.support import _signals
    from mjtrack.errors import ConfigError

    def raised(how):
        try:
            try:
                raise KeyboardInterrupt
            except KeyboardInterrupt as kbi:
                if how == "from None":
                    raise ConfigError("controller.target", "its own") from None
                if how == "from it":
                    raise ConfigError("controller.target", "its own") from kbi
                raise ConfigError("controller.target", "its own")
        except ConfigError as exc:
            return exc

    assert _signals.interrupting(raised("from None")) is None
    assert isinstance(_signals.interrupting(raised("from it")), KeyboardInterrupt)
    assert isinstance(_signals.interrupting(raised("implicitly")), KeyboardInterrupt)


@pytest.mark.parametrize("spread", [1e308, 50.5])
def test_a_start_spread_past_the_divergence_limit_is_refused(spread):
    # F20: 1e308 printed numpy's overflow warning at reset, and every episode ended at once
    from mjtrack.envs import TrackingEnv
    from mjtrack.errors import ConfigError

    with pytest.raises(ConfigError, match=r"^start_spread: expected a distance in \[0, 50\] m"):
        TrackingEnv("hovercraft_unicycle", start_spread=spread)


def test_a_noise_seed_is_a_64_bit_whole_number(tmp_path, capsys):
    # the seed took a 400-digit integer where every other whole number is TOML's 64-bit range
    code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", str(tmp_path / "o"), "--set",
                            "disturbance.sensor_noise.position=0.01", "--set",
                            "disturbance.sensor_noise.seed=" + "1" + "0" * 400], capsys)
    assert code == 2 and err.startswith("mjtrack: error: disturbance.sensor_noise.seed: expected a whole number"), err


def test_a_campaign_rows_trace_of_a_run_without_a_row_is_none():
    # F8's guard: a run with no row (a child that died before the first, once) had an IndexError for a trace.
    from mjtrack.sim import runner
    from mjtrack.studies.campaign import worker

    columns = ["t", "x", "y", "yaw", "e_x", "e_y", "V3"]
    result = runner.Result(columns, np.zeros((0, len(columns))), "error", "it died", 0, 0.0, 0.0, 0.0, 0.0)
    assert worker._trace(result, 1.0) is None
