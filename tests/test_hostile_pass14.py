"""The fourteenth hostile pass's findings, each closed where its class passes, with properties over variants."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from conftest import StubLog
from mjtrack.verdict import requirements

KNOWN = requirements.signals(2, ("a", "b"), 1)


class _ResetLog(StubLog):
    """A log whose last row is the state MuJoCo reset to (``last_valid`` -2), as the runner marks it."""

    last_valid = -2
    status = "diverged"

    @property
    def own_rows(self):
        return len(self.log) - 1


FORMULAS = st.sampled_from(["eventually (err <= {c})", "always (err <= {c})", "eventually[0:{a}] (err <= {c})",
                            "always[0:{a}] (err <= {c})", "(err <= {d}) until[0:{a}] (err <= {c})",
                            "eventually[{a}:{a}] (err <= {c})"])


@settings(max_examples=60, deadline=None)
@given(form=FORMULAS, c=st.floats(0.0, 2.0), d=st.floats(0.0, 3.0), a=st.sampled_from([0.1, 0.3, 0.5, 0.8, 1.0]),
       err=st.lists(st.floats(0.0, 3.0), min_size=11, max_size=11), reset=st.floats(-1e3, 1e3))
def test_the_row_mujoco_reset_to_never_decides_a_requirement(form, c, d, a, err, reset):
    # pass 14: a reset onto the target read "eventually (err <= 0.01)" satisfied, though the vehicle never came
    # within 0.5 m. Whatever the reset row holds, the value is that of the rows before it, or undecided where
    # the formula reads up to the last own row (the motion after it is unknown)
    reqs = requirements.parse_table({"r": form.format(c=c, d=d, a=a)}, KNOWN)
    t = np.linspace(0.0, 1.1, 12)  # 11 own rows over [0, 1], then the reset row at 1.1
    e = np.array([*err, abs(reset)])
    why = {}
    got = requirements.evaluate(reqs, _ResetLog(t, e_x=e, e_y=0 * t), None, KNOWN, why)["r"]
    other = e.copy()
    other[-1] = 0.0 if reset else 1e6
    assert requirements.evaluate(reqs, _ResetLog(t, e_x=other, e_y=0 * t), None, KNOWN)["r"] == got
    _, hi = requirements.reach(reqs["r"].spec(), 1.0)
    if hi >= 1.0 - 1e-9:
        assert got is None and "last own state" in why["r"], why
    else:  # decided on the own rows alone, as on a log that ends there
        assert got == requirements.evaluate(reqs, StubLog(t[:-1], e_x=e[:-1], e_y=0 * t[:-1]), None, KNOWN)["r"]


@pytest.mark.physics
def test_a_reset_run_is_summarised_on_the_vehicles_own_rows():
    # pass 14's case: at 2 Hz the hovercraft blows up, MuJoCo warns and resets it onto the target (error 0)
    import mjtrack

    r = mjtrack.run("hovercraft_setpoint", set={"controller.rate": 2.0, "reference.position": [0.0, 0.0],
                                                "requirements": {"reach": "eventually (err <= 0.01)"}})
    s, res = r.summary, r.result
    assert s["outcome"]["reason"] == "mujoco_warned" and res.own_rows == len(res.log) - 1
    err = res.position_error()[:-1]
    t = res.column("t")[:-1]
    assert err[-1] > 0.5 and res.position_error()[-1] < 0.01  # the reset row sits on the target
    assert s["mean_position_error_last_10pct_m"] == float(err[t >= t[-1] - 0.1 * (t[-1] - t[0])].mean())
    assert s["requirements"]["reach"] is None and "last own state" in s["requirements_undecided"]["reach"]


def _plant(path, kind, tmp):
    """``path`` replaced by what is not a file of mjtrack's: a FIFO, a link to one, a directory, a link to a file."""
    import os

    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "directory":
        path.mkdir()
    elif kind == "link to a fifo":
        os.mkfifo(tmp / "fifo")
        path.symlink_to(tmp / "fifo")
    else:
        (tmp / "elsewhere.json").write_text('{"stamp": [], "closure": []}')
        path.symlink_to(tmp / "elsewhere.json")


KINDS = ["fifo", "link to a fifo", "directory", "link to a file"]


@settings(max_examples=8, deadline=None)
@given(kind=st.sampled_from(KINDS))
def test_the_compiled_sources_memo_in_any_damage_is_a_parse_never_a_hang(tmp_path_factory, kind):
    # pass 14: a FIFO at the memo hung every command at import, where SIGTERM could not stop it
    import hashlib
    import os
    import subprocess
    import sys

    import mjtrack
    from conftest import ROOT

    tmp = tmp_path_factory.mktemp("memo")
    pkg = os.path.dirname(os.path.abspath(mjtrack.__file__))
    memo = tmp / "xdg" / "mjtrack" / f"compiled-sources-{hashlib.sha256(pkg.encode()).hexdigest()[:16]}.json"
    memo.parent.mkdir(parents=True)
    _plant(memo, kind, tmp)
    before = os.lstat(memo)
    got = subprocess.run([sys.executable, "-c", "from mjtrack.support import _jit; print(len(_jit.compiled_sources()))"],
                         capture_output=True, text=True, timeout=60, cwd=tmp,
                         env={**os.environ, "XDG_CACHE_HOME": str(tmp / "xdg"), "PYTHONPATH": str(ROOT)})
    assert got.returncode == 0 and int(got.stdout) > 5, got.stderr
    after = os.lstat(memo)  # not replaced: it is not mjtrack's
    assert (after.st_ino, after.st_mode) == (before.st_ino, before.st_mode)


@settings(max_examples=8, deadline=None)
@given(kind=st.sampled_from(KINDS))
def test_a_damaged_specialised_copy_is_refused_without_a_hang(tmp_path_factory, kind):
    # pass 14: a FIFO at a generated module hung every command; refused, the caller compiles from a private copy
    import os
    import subprocess
    import sys

    from conftest import ROOT

    tmp = tmp_path_factory.mktemp("spec")
    path = tmp / "mjtrack.vehicles.equations__x.py"
    _plant(path, kind, tmp)
    code = ("import sys; from pathlib import Path; from mjtrack.support import specialise\n"
            "from mjtrack.errors import MjtrackError\n"
            f"try:\n    specialise._write(Path({str(path)!r}), '# text\\n')\n"
            "except MjtrackError as exc:\n    print('refused:', exc)\n")
    got = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert got.returncode == 0 and got.stdout.startswith("refused:"), (got.stdout, got.stderr)


_TOML_VALUES = st.one_of(st.dates(), st.times(), st.datetimes(), st.text(max_size=5), st.floats(0.1, 1.0),
                         st.booleans(), st.lists(st.integers(0, 3), max_size=2),
                         st.dictionaries(st.sampled_from("ab"), st.integers(0, 3), max_size=1))


@settings(max_examples=25, deadline=None)
@given(key=st.sampled_from(["description", "controller.ke"]), values=st.lists(_TOML_VALUES, min_size=1, max_size=3))
def test_a_choices_values_are_checked_as_the_scenario_checks_its_key(tmp_path_factory, key, values):
    # pass 14: a TOML date in a choice passed the load, then json.dumps raised TypeError mid-campaign
    import tomli_w

    from mjtrack.errors import ConfigError
    from mjtrack.inputs import scenario as scenario_mod
    from mjtrack.studies.campaign import spec

    tmp = tmp_path_factory.mktemp("c")
    f = tmp / "c.toml"
    f.write_text(tomli_w.dumps({"name": "c", "scenario": "hovercraft_unicycle", "samples": 1,
                                "vary": {key: {"choice": values}}}))
    base = scenario_mod.load(spec._scenario_path("hovercraft_unicycle", tmp))
    bad = []
    for j, v in enumerate(values):
        scen = dict(base, controller=dict(base["controller"]))
        scenario_mod.set_path(scen, key, v)
        try:
            scenario_mod.check(scen)
        except ConfigError:
            bad.append(j)
    if bad:
        with pytest.raises(ConfigError, match=rf'^vary\."{key}"\.choice\[{bad[0]}\]: '):
            spec.load(f)
    else:
        assert spec.load(f).vary[key].params == tuple(values)


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """A run directory and a campaign directory, as mjtrack wrote them."""
    from conftest import ROOT

    import subprocess
    import sys

    tmp = tmp_path_factory.mktemp("made")
    (tmp / "c.toml").write_text('name = "c"\nscenario = "hovercraft_unicycle"\nsamples = 2\nseed = 1\n[set]\n'
                                'duration = 0.2\n[vary]\n"controller.ke" = { uniform = [0.3, 0.5] }\n')
    for args in (["run", "hovercraft_unicycle", "--set", "duration=0.2", "--out", "run", "--quiet"],
                 ["campaign", "c.toml", "--out", "camp", "--workers", "1", "--quiet"]):
        got = subprocess.run([sys.executable, "-m", "mjtrack", *args], cwd=tmp, capture_output=True, text=True,
                             timeout=900, env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})
        assert got.returncode == 0, got.stderr
    return tmp


def _snapshot(d):
    # the inode too: a figure redrawn to the same bytes is still a file replaced
    return {p.relative_to(d).as_posix(): (p.read_bytes(), p.stat().st_ino) for p in sorted(d.rglob("*")) if p.is_file()}


@pytest.mark.physics
@settings(max_examples=8, deadline=None)
@given(kind=st.sampled_from(["run", "camp"]), edit=st.sets(st.sampled_from(
    ["report.html", "campaign.json", "figures/theorem1.png", "figures/figure1_xy.png", "figures/error_traces.png",
     "figures/robustness_vs_keys.png"]), max_size=2))
def test_plot_replaces_only_files_as_mjtrack_wrote_them_and_refuses_before_the_first(made, tmp_path_factory, kind,
                                                                                       edit):
    # pass 14: plot rewrote an edited figure of a marked directory, and with report.html edited too exited 2
    # after rewriting the figures
    import shutil

    from conftest import run_cli

    d = tmp_path_factory.mktemp("p") / kind
    shutil.copytree(made / kind, d, symlinks=True)
    edit = {e for e in edit if (d / e).is_file()}  # each name is one kind's (campaign.json, figure1_xy.png)
    for e in edit:
        (d / e).write_bytes(b"the user's own\n")
    before = _snapshot(d)
    from mjtrack.cli import main

    code = main(["plot", str(d)])
    assert {"report.html", "figures/theorem1.png" if kind == "run" else "campaign.json"} <= set(before)
    if edit:
        assert code == 2 and _snapshot(d) == before  # nothing rewritten, the edits kept
    else:
        assert code == 0


@settings(max_examples=30, deadline=None)
@given(where=st.sampled_from(["reset", "compute", "init"]), sig=st.sampled_from(["SIGTERM", "SIGINT", "SIGHUP"]),
       handler=st.sampled_from(["ignore", "default", "exits", "nothing"]))
def test_a_controllers_own_signal_handler_is_put_back_after_each_call(where, sig, handler):
    # pass 14: with isolation = "none", SIG_IGN set in reset() made mjtrack run on through SIGTERM and exit 0
    import signal

    from mjtrack.control import protocol
    from mjtrack.support import _signals

    s = getattr(signal, sig)

    def install():
        def exits(signum, frame):
            raise SystemExit(0)
        signal.signal(s, {"ignore": signal.SIG_IGN, "default": signal.SIG_DFL, "exits": exits,
                          "nothing": lambda signum, frame: None}[handler])

    class Ctl:
        def __init__(self):
            if where == "init":
                install()

        def reset(self):
            if where == "reset":
                install()

        def compute(self, t, p, R, v, w, ref, model):
            if where == "compute":
                install()
            return np.zeros(2)

    saved = {x: signal.getsignal(x) for x in _signals.SIGNALS}
    try:
        _signals.running()
        with _signals.user_code():
            ctl = Ctl()
        protocol.reset(ctl)
        state = type("S", (), {"p": np.zeros(2), "R": np.eye(2), "v": np.zeros(2), "w": np.zeros(1)})()
        with _signals.deferred():
            protocol.evaluate(ctl, 0.0, state, np.zeros((4, 2)), None, 2)
        assert all(signal.getsignal(x) is _signals._raise for x in _signals.SIGNALS)
    finally:
        for x, h in saved.items():
            signal.signal(x, h)


@settings(max_examples=60, deadline=None)
@given(op=st.sampled_from(["once[{a}:{b}] (err <= 1)", "historically[{a}:{b}] (err <= 1)",
                           "(err <= 2) since[{a}:{b}] (err <= 1)"]),
       a=st.sampled_from([0, 0.25, 0.5]), width=st.sampled_from([0, 0.25, 1.0]), shift=st.sampled_from([None, 0, 0.5, 1, 2]))
def test_a_past_window_before_every_logs_start_is_refused_before_the_run(op, a, width, shift):
    # pass 14: historically[0:1] p, once[1:2] p, p since[0:1] q ran, then were undecided on every log
    from mjtrack.errors import ConfigError

    b = a + width
    formula = op.format(a=a, b=b)
    if shift is not None:
        formula = f"eventually[{shift}:{shift}] ({formula})"
    starts = (shift or 0) - b  # the earliest time it reads, at t = 0
    if starts < 0:
        with pytest.raises(ConfigError, match=r"^requirements\.r: reads from t = .* before any log starts"):
            requirements.parse_table({"r": formula}, KNOWN)
    else:
        reqs = requirements.parse_table({"r": formula}, KNOWN)
        t = np.linspace(0.0, 3.0, 31)
        why = {}
        requirements.evaluate(reqs, StubLog(t, e_x=0.5 + 0 * t, e_y=0 * t), None, KNOWN, why)
        assert "log spans" not in why.get("r", ""), why


@pytest.mark.physics
def test_an_empty_numba_cache_dir_is_unset_and_writes_nothing_where_you_stand(tmp_path):
    # pass 14: NUMBA_CACHE_DIR="" was Path("") == ".": 40 MB of cache in the working directory, outside --out
    import os
    import subprocess
    import sys

    from conftest import ROOT
    from mjtrack.support import _jit

    env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_CACHE_DIR": ""}
    got = subprocess.run([sys.executable, "-m", "mjtrack", "run", "hovercraft_unicycle", "--set", "duration=0.05",
                          "--out", "o", "--quiet", "--no-figures", "--no-report"], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=900)
    assert got.returncode == 0, got.stderr
    assert sorted(os.listdir(tmp_path)) == ["o"]
    said = subprocess.run([sys.executable, "-c", "from mjtrack.support import _jit; print(_jit.cache_dir())"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert said.stdout.strip() == str(_jit.CACHE_DIR)


@pytest.mark.physics
def test_lsodas_own_warning_is_not_printed_beside_mjtracks_lines(tmp_path):
    # pass 14: the diverged run's continuous rerun printed scipy's two-line "lsoda: Illegal input detected"
    import os
    import subprocess
    import sys

    from conftest import ROOT

    got = subprocess.run([sys.executable, "-m", "mjtrack", "run", "hovercraft_unicycle", "--set", "duration=0.2",
                          "--set", "initial.angular_velocity=1e200", "--out", "o", "--quiet", "--no-figures",
                          "--no-report"], cwd=tmp_path, capture_output=True, text=True, timeout=900,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert got.returncode == 1 and "rerun in continuous time" in got.stderr, got.stderr
    assert all(line.startswith("mjtrack: ") for line in got.stderr.splitlines()), got.stderr


@settings(max_examples=20, deadline=None)
@given(mark=st.sampled_from([".mjtrack-run", ".mjtrack-partial"]), rel=st.sampled_from(["a.txt", "figures/b.png"]),
       edited=st.booleans())
def test_the_one_writer_replaces_only_a_file_a_manifest_lists(tmp_path_factory, mark, rel, edited):
    import json

    from mjtrack.outputs import files

    d = tmp_path_factory.mktemp("w")
    (d / mark).write_text(json.dumps({"mjtrack": "run", "files": {}}) + "\n")
    if edited:  # a file of the same name that no manifest lists: the user's, never replaced
        (d / rel).parent.mkdir(exist_ok=True)
        (d / rel).write_bytes(b"the user's")
        with pytest.raises(files.UnsafeOutput, match="no manifest of mjtrack's lists it"):
            files.write(d, rel, b"second")
        assert (d / rel).read_bytes() == b"the user's"
        assert files.check_replaceable(d, ["x"]) is None
        with pytest.raises(files.UnsafeOutput, match="mjtrack did not write it as it is now"):
            files.check_replaceable(d, [rel])
    else:
        files.write(d, rel, b"first")
        files.write(d, rel, b"second")
        assert (d / rel).read_bytes() == b"second" and files.owned(d, rel) == (mark == ".mjtrack-run")
