"""Class 7, outputs: what is planted in or near an output directory never redirects a write or a delete.

Each choke point has a Hypothesis property over its variants and regression tests for the cases of the
issue: the one writer (``mjtrack.outputs.files``: planted symlinks at every name mjtrack writes), the
manifest (``--force`` deletes only what it lists with a matching hash), the campaign lock (a stale lock
taken by exactly one of N racers), and ``Result.save`` given what is not a path.
"""

from __future__ import annotations

import functools
import hashlib
import json
import multiprocessing
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from conftest import ROOT, SCENARIOS, rehash, run_cli

from mjtrack.errors import ConfigError
from mjtrack.outputs import files, rundir

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def snapshot(root: Path) -> dict[str, str]:
    """Every entry below ``root`` (not followed): a file's sha256, a link's target, ``dir``."""
    out = {}
    for here, dirs, names in os.walk(root):
        for n in [*dirs, *names]:
            p = Path(here, n)
            key = p.relative_to(root).as_posix()
            if p.is_symlink():
                out[key] = "-> " + os.readlink(p)
            elif p.is_dir():
                out[key] = "dir"
            else:
                out[key] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def fake_run(path: Path, contents: dict[str, str], kind: str = "run") -> Path:
    """A run directory as mjtrack publishes one, without simulating: ``contents`` written, marked, published."""
    tmp = rundir.make_temp(path)
    for rel, text in contents.items():
        files.write(tmp, rel, text)
    rundir.mark_run(tmp, kind=kind)
    rundir.publish(tmp, path, force=False, kind=kind)
    return path


RUN_FILES = {"log.csv": "t,x\n0,1\n", "summary.json": "{}\n", "figures/figure1_xy.png": "png",
             "report.html": "<html></html>\n"}


@pytest.fixture
def world(tmp_path):
    """``d``: an output directory; ``outside``: what no write into it may change (a file, a dir)."""
    outside = tmp_path / "outside"
    (outside / "dir").mkdir(parents=True)
    (outside / "victim.txt").write_text("precious\n")
    d = fake_run(tmp_path / "d", RUN_FILES)
    (d / "user.txt").write_text("the user's\n")  # a file inside the directory that is not mjtrack's
    return d, outside


# --- one writer ---------------------------------------------------------------------------------------

#: The names mjtrack writes in a run directory, its subdirectories, and the fixed temporaries it used to write through.
WRITTEN = ["report.html", ".report.html.tmp", "summary.json", "log.csv", ".log.csv.tmp", "figures",
           "figures/figure1_xy.png", "figures/.figure1_xy.png.tmp", "witnesses", "runs.csv", rundir.RUN_MARK]
TARGETS = ["outside/victim.txt", "outside/dir", "outside/missing", "d/user.txt", "d/figures", "d/nothing"]


def _plant(tmp_path: Path, d: Path, name: str, target: str) -> Path:
    link = d / name
    if link.is_dir() and not link.is_symlink():
        shutil.rmtree(link)
    else:
        link.unlink(missing_ok=True)
    link.parent.mkdir(parents=True, exist_ok=True)
    link.symlink_to(tmp_path / target)
    return link


def _write_everything(d: Path) -> None:
    """What a run, a plot, a report and a campaign write, each through the one writer; refusals are fine."""
    for op in (lambda: files.write(d, "report.html", "<html>new</html>"),
               lambda: files.write(d, "summary.json", "{\"new\": 1}\n"),
               lambda: files.write(d, "log.csv", "t\n1\n"),
               lambda: files.write(d, "figures/figure1_xy.png", b"new png"),
               lambda: files.write(d, "witnesses/trial0.toml", "x = 1\n"),
               lambda: files.append(d, "runs.csv", b"1,2\n"),
               lambda: files.makedirs(d, "runs")):
        try:
            op()
        except files.UnsafeOutput:
            pass


@SETTINGS
@given(st.lists(st.tuples(st.sampled_from(WRITTEN), st.sampled_from(TARGETS)), min_size=1, max_size=4,
                unique_by=lambda t: t[0]))
def test_no_planted_symlink_is_written_through(tmp_path_factory, plants):
    tmp_path = tmp_path_factory.mktemp("w")
    outside = tmp_path / "outside"
    (outside / "dir").mkdir(parents=True)
    (outside / "victim.txt").write_text("precious\n")
    d = fake_run(tmp_path / "d", RUN_FILES)
    (d / "user.txt").write_text("the user's\n")
    links = {}
    for name, target in plants:
        if any(name.startswith(f"{other}/") for other, _ in plants if other != name):
            continue  # a link planted at a parent replaces this one's directory
        links[name] = os.readlink(_plant(tmp_path, d, name, target))
    before = snapshot(outside)
    _write_everything(d)
    assert snapshot(outside) == before  # nothing outside changed, nothing was created there
    assert (d / "user.txt").read_text() == "the user's\n"
    for name, target in links.items():  # every link is still there, as it was: refused, never replaced or followed
        if not any(name.startswith(f"{o}/") for o in links if o != name):
            assert os.readlink(d / name) == target, name


def test_report_through_a_planted_temporary_leaves_the_outside_file(world, tmp_path):
    # the issue: `mjtrack report DIR` followed DIR/.report.html.tmp (rundir.replace_file) over a file outside DIR
    d, outside = world
    (d / ".report.html.tmp").symlink_to(outside / "victim.txt")
    files.write(d, "report.html", "<html>new</html>")
    assert (outside / "victim.txt").read_text() == "precious\n"
    assert (d / "report.html").read_text() == "<html>new</html>" and (d / ".report.html.tmp").is_symlink()


def test_plot_through_a_symlinked_figures_dir_is_refused(world):
    d, outside = world
    shutil.rmtree(d / "figures")
    (d / "figures").symlink_to(outside / "dir")
    with pytest.raises(files.UnsafeOutput, match="figures is a symlink"):
        files.write(d, "figures/figure1_xy.png", b"png")
    assert list((outside / "dir").iterdir()) == []


def test_a_symlink_at_the_name_itself_is_refused_not_replaced(world):
    d, outside = world
    (d / "report.html").unlink()
    (d / "report.html").symlink_to(outside / "victim.txt")
    with pytest.raises(files.UnsafeOutput, match="it is a symlink"):
        files.write(d, "report.html", "<html>new</html>")
    assert (d / "report.html").is_symlink() and (outside / "victim.txt").read_text() == "precious\n"


def test_paths_that_leave_the_directory_are_refused(world):
    d, _ = world
    for rel in ("../x", "/tmp/x", "a/../../x", ""):
        with pytest.raises(ValueError):
            files.write(d, rel, "x")


def test_writes_are_listed_in_the_manifest_with_their_hash(world):
    d, _ = world
    files.write(d, "figures/new.png", b"abc")
    files.append(d, "runs.csv", b"1\n")
    files.append(d, "runs.csv", b"2\n")
    listed = json.loads((d / rundir.RUN_MARK).read_text())["files"]
    assert listed["figures/new.png"] == hashlib.sha256(b"abc").hexdigest()
    assert listed["runs.csv"] == hashlib.sha256(b"1\n2\n").hexdigest()
    assert rundir.foreign(d) == d / "user.txt"  # the user's file is the one thing not listed


def test_rmtree_walks_by_descriptors():
    # discard and the stale temporaries rely on it: shutil.rmtree never follows a link below its top
    assert shutil.rmtree.avoids_symlink_attacks


# --- the manifest, and --force --------------------------------------------------------------------------

HOSTILE = st.sampled_from(["mark text in a new file", "mark text in a listed file", "edited listed file",
                           "moved-in marked run", "moved-in run in figures", "symlink out", "file in figures",
                           "dangling symlink", "directory added", "manifest names an absolute path",
                           "manifest names a path up", "manifest names a path with a dot"])


def _make_hostile(tmp_path: Path, d: Path, what: str) -> Path:
    """Do ``what`` to the run directory ``d``; returns the user's thing that must survive."""
    if what == "mark text in a new file":
        p = d / "notes.txt"
        p.write_text(f"my notes {rundir.MARK}\n")
    elif what == "mark text in a listed file":
        p = d / "log.csv"
        p.write_text(f"mine now {rundir.MARK}\n")
    elif what == "edited listed file":
        p = d / "summary.json"
        p.write_text('{"edited": true}\n')
    elif what in ("moved-in marked run", "moved-in run in figures"):
        other = fake_run(tmp_path / "other", {"log.csv": "mine\n"})
        p = (d if what == "moved-in marked run" else d / "figures") / "other"
        other.rename(p)
    elif what == "symlink out":
        p = d / "link"
        p.symlink_to(tmp_path / "outside" / "victim.txt")
    elif what == "dangling symlink":
        p = d / "figures" / "gone"
        p.symlink_to(tmp_path / "nowhere")
    elif what.startswith("manifest names"):  # the sixth pass: --force deleted by it, then a traceback
        p = tmp_path / "outside" / "victim.txt"
        key = {"manifest names an absolute path": str(p), "manifest names a path up": "../outside/victim.txt",
               "manifest names a path with a dot": "./../outside/victim.txt"}[what]
        rec = json.loads((d / rundir.RUN_MARK).read_text())
        rec["files"][key] = hashlib.sha256(p.read_bytes()).hexdigest()
        (d / rundir.RUN_MARK).write_text(json.dumps(rec))
    elif what == "file in figures":
        p = d / "figures" / "mine.png"
        p.write_bytes(b"user png")
    else:
        p = d / "data"
        p.mkdir()
        (p / "x").write_text("x")
    return p


@SETTINGS
@given(st.lists(HOSTILE, min_size=1, max_size=3, unique=True))
def test_force_refuses_anything_not_listed_and_the_user_keeps_it(tmp_path_factory, hostile):
    tmp_path = tmp_path_factory.mktemp("f")
    (tmp_path / "outside").mkdir()
    (tmp_path / "outside" / "victim.txt").write_text("precious\n")
    d = fake_run(tmp_path / "d", RUN_FILES)
    kept = [_make_hostile(tmp_path, d, what) for what in hostile]
    before, outside = snapshot(d), snapshot(tmp_path / "outside")
    with pytest.raises(ConfigError) as exc:
        rundir.check_dir_target("--out", str(d), force=True)
    msg = str(exc.value)
    assert msg.startswith("--out:") and "--force" in msg and "\n" not in msg
    # the run checked, then the user's thing arrived: publish checks again, and nothing is deleted
    tmp = rundir.make_temp(d)
    files.write(tmp, "log.csv", "new\n")
    rundir.mark_run(tmp)
    with pytest.raises(rundir.OutputError):
        rundir.publish(tmp, d, force=True)
    assert snapshot(d) == before and snapshot(tmp_path / "outside") == outside
    assert all(os.path.lexists(p) for p in kept)
    # and deleting by the manifest takes only what it lists with a matching hash
    files.remove_owned(d)
    assert all(os.path.lexists(p) for p in kept) and snapshot(tmp_path / "outside") == outside
    # a manifest that names a path outside vouches for nothing: nothing is deleted by it
    vouched = not any(what.startswith("manifest names") for what in hostile)
    assert (d / "report.html").exists() != vouched and not (d / rundir.RUN_MARK).exists()


def test_force_replaces_what_mjtrack_wrote_whole(tmp_path):
    d = fake_run(tmp_path / "d", RUN_FILES)
    files.write(d, "figures/extra.png", b"later")  # a write after the publish (mjtrack plot) is listed too
    assert rundir.check_dir_target("--out", str(d), force=True) == d
    fake_run_over = rundir.make_temp(d)
    files.write(fake_run_over, "log.csv", "second\n")
    rundir.mark_run(fake_run_over)
    rundir.publish(fake_run_over, d, force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]  # the old run is gone, nothing left beside it
    assert (d / "log.csv").read_text() == "second\n" and not (d / "figures").exists()


def test_marked_file_text_is_not_a_mark(tmp_path):
    # the issue: --force deleted any file containing `written-by-mjtrack` (rundir.is_marked_file)
    user = tmp_path / "clip.mp4"
    user.write_bytes(b"my video " + rundir.MARK.encode())
    with pytest.raises(ConfigError, match="mjtrack did not write it"):
        rundir.check_file_target("--video", user, force=True)


def test_a_video_is_recognised_by_the_manifest_beside_it(tmp_path):
    path = tmp_path / "clip.mp4"
    for attempt in range(2):  # the second replaces the first: it is listed in .mjtrack-files with its hash
        tmp = rundir.make_temp(path)
        (tmp / path.name).write_bytes(b"video %d" % attempt)
        rundir.check_file_target("--video", path, force=True) if attempt else None
        files.place(tmp, path, replace=attempt > 0 and rundir.owned_file(path))
        rundir.discard(tmp)
    assert path.read_bytes() == b"video 1"
    assert json.loads((tmp_path / files.FILES_MARK).read_text())["files"] == {
        "clip.mp4": hashlib.sha256(b"video 1").hexdigest()}
    path.write_bytes(b"edited by the user")
    with pytest.raises(ConfigError, match="mjtrack did not write it"):
        rundir.check_file_target("--video", path, force=True)


def test_cli_force_refuses_a_moved_in_run(tmp_path, capsys):
    d = fake_run(tmp_path / "d", RUN_FILES)
    fake_run(tmp_path / "other", {"log.csv": "mine\n"}).rename(d / "other")
    code, _, err = run_cli(["run", str(SCENARIOS / "hovercraft_unicycle.toml"), "--out", str(d), "--force",
                            "--quiet"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--force" in err and "Traceback" not in err, err
    assert (d / "other" / "log.csv").read_text() == "mine\n"


# --- the lock -------------------------------------------------------------------------------------------


def _racer(out: str, start, done, wins) -> None:
    from mjtrack.studies.campaign import _take_lock

    start.wait()
    try:
        fd = _take_lock(Path(out))
    except ConfigError:
        done.wait()
        return
    with wins.get_lock():
        wins.value += 1
    done.wait()  # held until every racer has tried
    os.close(fd)


@pytest.mark.parametrize("round_", range(10))
def test_a_stale_lock_is_taken_by_exactly_one_of_many(tmp_path, round_):
    # the issue: unlink-then-create let two of the racers take one stale lock (40 of 200 races)
    from mjtrack.studies.campaign.store import LOCK

    d = fake_run(tmp_path / "c", {"runs.csv": "h\n"}, kind="campaign")
    (d / LOCK).write_text(json.dumps({"pid": 2 ** 22 + 1}))  # a crashed campaign's: no such process
    n = 8
    ctx = multiprocessing.get_context("fork")
    start, done, wins = ctx.Barrier(n), ctx.Barrier(n), ctx.Value("i", 0)
    procs = [ctx.Process(target=_racer, args=(str(d), start, done, wins)) for _ in range(n)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
    assert [p.exitcode for p in procs] == [0] * n and wins.value == 1


# --- Result.save ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [None, 3, 1.5, b"bytes", ["runs/x"]])
def test_save_of_what_is_not_a_path_is_one_line(tmp_path, monkeypatch, bad):
    from mjtrack.api import RunResult

    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match="^directory: expected a directory path") as exc:
        object.__new__(RunResult).save(bad)
    assert "\n" not in str(exc.value) and list(tmp_path.iterdir()) == []  # no ./None


# --- files mjtrack reads back: one reader (files.read_json), one line for anything else -------------------------

JSON_DAMAGE = ["fifo", "directory", "symlink", "deep array", "deep object", "not utf-8", "not json", "a list",
               "a number", "over the limit"]


def _damage_json(path: Path, how: str, good: bytes) -> None:
    if os.path.lexists(path):
        os.unlink(path)
    if how == "fifo":
        os.mkfifo(path)
    elif how == "directory":
        path.mkdir()
    elif how == "symlink":
        (path.parent / "real.json").write_bytes(good)
        path.symlink_to(path.parent / "real.json")
    else:
        path.write_bytes({"deep array": b"[" * 200000, "deep object": b'{"a":' * 100000 + b"1" + b"}" * 100000,
                          "not utf-8": b'{"a": "\xff"}', "not json": b"{'a': 1}", "a list": b"[1, 2]",
                          "a number": b"5", "over the limit": b'{"a": "' + b"x" * 2048 + b'"}'}[how])


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(how=st.sampled_from(JSON_DAMAGE))
def test_a_json_file_mjtrack_reads_back_is_its_kind_or_one_valueerror_never_a_hang(tmp_path_factory, monkeypatch,
                                                                                   how):
    # The seventh pass: a FIFO in place of .mjtrack-run or campaign-meta.json hung --force, report, plot and
    # --resume; a deep nesting raised RecursionError; a list where an object was, AttributeError.
    import signal

    monkeypatch.setattr(files, "JSON_LIMIT", 1024)
    path = tmp_path_factory.mktemp("j") / "summary.json"
    _damage_json(path, how, b'{"a": 1}')

    def hung(signum, frame):
        raise TimeoutError("read_json blocked")

    saved = signal.signal(signal.SIGALRM, hung)
    signal.alarm(10)
    try:
        with pytest.raises((ValueError, OSError)) as exc:
            files.read_json(path)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, saved)
    assert not isinstance(exc.value, TimeoutError) and "\n" not in str(exc.value)
    path.unlink() if not path.is_dir() or path.is_symlink() else path.rmdir()
    path.write_bytes(b'{"a": 1}')
    assert files.read_json(path) == {"a": 1}


@pytest.fixture(scope="module")
def a_real_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("real") / "run"
    code = subprocess.run([sys.executable, "-m", "mjtrack", "run", str(SCENARIOS / "hovercraft_unicycle.toml"),
                           "--out", str(out), "--set", "duration=0.2", "--quiet"], capture_output=True, text=True,
                          timeout=600, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert code.returncode == 0, code.stderr
    return out


RECORD_DAMAGE = JSON_DAMAGE[:-1] + ["requirements a string", "theorem1 a list", "final a number", "message a dict"]


@pytest.mark.physics  # a 0.2 s run, once, then report and plot on copies
@settings(max_examples=16, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(which=st.sampled_from([files.RUN_MARK, "summary.json"]), how=st.sampled_from(RECORD_DAMAGE),
       command=st.sampled_from(["report", "plot"]))
def test_report_and_plot_of_a_directory_holding_what_mjtrack_did_not_write_is_one_line(a_real_run, tmp_path_factory,
                                                                                        capsys, which, how, command):
    import shutil

    d = tmp_path_factory.mktemp("copy") / "run"
    shutil.copytree(a_real_run, d, symlinks=True)
    good = (d / which).read_bytes()
    if how in JSON_DAMAGE:
        _damage_json(d / which, how, good)
    else:
        record = json.loads(good)
        field, value = {"requirements a string": ("requirements", "x"), "theorem1 a list": ("theorem1", [1]),
                        "final a number": ("final", 5), "message a dict": ("message", {"a": 1})}[how]
        record[field] = value
        (d / which).write_text(json.dumps(record))
    if which == "summary.json" and (d / which).is_file() and not (d / which).is_symlink():  # rehashed: as the user can
        rehash(d, which)
    code, _, err = run_cli([command, str(d)], capsys)
    assert code in (0, 2) and "Traceback" not in err, err
    if code == 2:
        assert len(err.strip().splitlines()) == 1, err


@pytest.fixture(scope="module")
def a_campaign(tmp_path_factory):
    where = tmp_path_factory.mktemp("camp")
    (where / "c.toml").write_text(f'name = "c"\nscenario = "{SCENARIOS / "hovercraft_unicycle.toml"}"\nsamples = 2\n'
                                  '[set]\nduration = 0.1\n')
    got = subprocess.run([sys.executable, "-m", "mjtrack", "campaign", str(where / "c.toml"), "--out", str(where / "o"),
                          "--workers", "1", "--quiet"], capture_output=True, text=True, timeout=600,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert got.returncode == 0, got.stderr
    return where


@pytest.mark.physics  # a campaign of two 0.1 s runs, once; then --resume on copies
@pytest.mark.parametrize("field, value, digest", [("inputs", [1], "other"), ("inputs", "x", "other"),
                                                  ("inputs", 5, "other"), ("wall_time_s", "x", None),
                                                  ("wall_time_s", [1], None), ("wall_time_s", float("nan"), None)])
def test_resume_of_a_campaign_whose_record_has_a_field_of_another_type_is_one_line_or_a_resume(
        a_campaign, tmp_path, capsys, field, value, digest):
    # The eighth pass: "inputs" of another type was a TypeError from provenance.changed, and "wall_time_s" a
    # string a TypeError at the end of the resume, which left the lock behind for every later --resume.
    out = tmp_path / "o"
    shutil.copytree(a_campaign / "o", out, symlinks=True)
    meta = json.loads((out / "campaign-meta.json").read_text())
    meta[field] = value
    if digest is not None:
        meta["digest"] = digest
    (out / "campaign-meta.json").write_text(json.dumps(meta))
    rehash(out, "campaign-meta.json")  # vouched for, as a user can: else the resume refuses it as edited, first
    for attempt in range(2):  # and again: the lock it left (a stale one, by design) takes no traceback either
        code, _, err = run_cli(["campaign", str(a_campaign / "c.toml"), "--out", str(out), "--resume", "--workers",
                                "1", "--quiet"], capsys)
        assert "Traceback" not in err, err
        if digest is not None:  # other inputs: refused, in one line that says it
            assert code == 2 and len(err.strip().splitlines()) == 1 and "--resume" in err, err
        else:  # the same inputs: it resumes (nothing left to run), its wall time counted afresh
            assert code == 0, err
            assert json.loads((out / "campaign-meta.json").read_text())["wall_time_s"] >= 0.0


# --- the ninth pass: what report and plot read from a directory they are handed -------------------------------

SECRET = b"root:x:0:0:the secret"
#: (where in the directory, what is planted there): a link to a secret file or directory, a FIFO, a directory.
READ_PLANTS = st.tuples(st.sampled_from(["scenario.toml", "figures/zz.png", "figures", "log.csv", "frames.npy",
                                         "runs.csv", "traces.npz"]),
                        st.sampled_from(["link to a file", "link to a directory", "fifo", "directory"]))


def _plant_read(tmp_path: Path, d: Path, rel: str, how: str) -> None:
    secret_dir = tmp_path / "secret"
    secret_dir.mkdir(exist_ok=True)
    for name in ("zz.png", "scenario.toml", "secret"):
        (secret_dir / name).write_bytes(SECRET)
    p = d / rel
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p)
    elif os.path.lexists(p):
        p.unlink()
    p.parent.mkdir(parents=True, exist_ok=True)
    if how == "link to a file":
        p.symlink_to(secret_dir / "secret")
    elif how == "link to a directory":
        p.symlink_to(secret_dir)
    elif how == "fifo":
        os.mkfifo(p)
    else:
        p.mkdir()


def _plant_reads(tmp_path: Path, d: Path, plants) -> None:
    for rel, how in sorted(plants, key=lambda p: p[0].count("/"), reverse=True):  # figures/zz.png before figures
        _plant_read(tmp_path, d, rel, how)


class _Hung(BaseException):
    """A read that blocked: no ``except OSError`` (TimeoutError is one) or ``except Exception`` takes it."""


def _no_hang(fn, seconds: int = 10):
    import signal

    def hung(signum, frame):
        raise _Hung("blocked")

    saved = signal.signal(signal.SIGALRM, hung)
    signal.alarm(seconds)
    try:
        return fn()
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, saved)


@SETTINGS
@given(st.lists(READ_PLANTS, min_size=1, max_size=3, unique_by=lambda t: t[0]))
def test_the_one_reader_never_follows_a_link_nor_blocks(tmp_path_factory, plants):
    # The ninth pass: report.html embedded scenario.toml -> /etc/passwd and figures/zz.png -> /proc/self/environ
    tmp_path = tmp_path_factory.mktemp("r")
    d = fake_run(tmp_path / "d", {"scenario.toml": "name = 'x'\n", "figures/zz.png": "png", "log.csv": "t\n0\n"})
    _plant_reads(tmp_path, d, plants)
    for rel, _ in plants:
        for name in (rel, f"{rel}/zz.png", f"{rel}/secret"):
            try:
                got = _no_hang(lambda: files.read_bytes(d, name))
            except (FileNotFoundError, ValueError) as exc:
                assert "\n" not in str(exc)
            else:
                raise AssertionError(f"read {name}: {got[:40]!r}")


def test_the_one_reader_reads_a_regular_file_up_to_its_limit(tmp_path):
    d = fake_run(tmp_path / "d", {"figures/a.png": "0123456789"})
    assert files.read_bytes(d, "figures/a.png") == b"0123456789"
    with pytest.raises(ValueError, match="over 9 bytes"):
        files.read_bytes(d, "figures/a.png", limit=9)
    with pytest.raises(FileNotFoundError):
        files.read_bytes(d, "figures/b.png")


@SETTINGS
@given(st.lists(READ_PLANTS, min_size=1, max_size=3, unique_by=lambda t: t[0]))
def test_report_of_a_handed_over_directory_embeds_only_its_own_regular_files(tmp_path_factory, plants):
    import base64
    import re

    from mjtrack.outputs import report

    tmp_path = tmp_path_factory.mktemp("p")
    d = fake_run(tmp_path / "d", {"summary.json": '{"scenario": "x"}\n', "scenario.toml": "name = 'x'\n",
                                  "figures/a.png": "png"})
    _plant_reads(tmp_path, d, plants)
    page = _no_hang(lambda: report.render(d))
    embedded = [base64.b64decode(m) for m in re.findall(r"data:image/png;base64,([A-Za-z0-9+/=]*)", page)]
    assert SECRET.decode() not in page and SECRET not in embedded
    untouched = all(rel != "figures" for rel, _ in plants)  # a.png, unless figures/ itself was replaced
    assert (b"png" in embedded) == untouched and ("name = &#39;x&#39;" in page) == all(
        rel != "scenario.toml" for rel, _ in plants)


def _fake_log(d: Path) -> None:
    from mjtrack.outputs.summary import core_columns

    cols = core_columns(2)
    files.write(d, "log.csv", ",".join(cols) + "\n" + "\n".join(",".join(["0.5"] * len(cols)) for _ in range(3)) + "\n")


@pytest.mark.parametrize("rel", ["log.csv", "frames.npy"])
@pytest.mark.parametrize("how", ["link to a file", "fifo", "directory"])
def test_plot_reads_the_log_and_frames_through_the_one_reader(tmp_path, rel, how):
    from mjtrack.outputs.summary import read_run

    d = fake_run(tmp_path / "d", {"summary.json": "{\"duration_s\": 1.0, \"steps\": 1000}\n"})
    _fake_log(d)
    assert read_run(d).frames is None
    _plant_read(tmp_path, d, rel, how)
    with pytest.raises(ConfigError, match=rel.replace(".", r"\.")) as exc:
        _no_hang(lambda: read_run(d))
    assert "\n" not in str(exc.value)
    if how == "link to a file":  # refused as a link, not read and found wanting
        assert "it is a symlink" in str(exc.value), exc.value


def _comparison_page(tmp_path: Path, name: str) -> str:
    from mjtrack.outputs import report

    record = {"scenario": "s", "controllers": {name: {"status": "ok"}}}
    d = fake_run(tmp_path / "c", {"comparison.json": json.dumps(record), f"{name}/{report.NAME}": "<html></html>"},
                 kind="comparison")
    return report.render(d)


def _hrefs(page: str) -> list[str]:
    from html.parser import HTMLParser

    found = []

    class P(HTMLParser):
        def handle_starttag(self, tag, attrs):
            found.extend(v for k, v in attrs if k == "href")

    P().feed(page)
    return found


@SETTINGS
@given(st.text(st.characters(blacklist_characters="/\x00", blacklist_categories=("Cs",)), min_size=1, max_size=24).filter(
    lambda n: n not in (".", "..") and len(n.encode()) < 200))
def test_a_link_made_from_a_name_is_relative_and_carries_no_scheme(tmp_path_factory, name):
    # The ninth pass: a controller named "javascript:alert(document.domain)" was <a href="javascript:...">
    from urllib.parse import unquote, urlsplit

    hrefs = _hrefs(_comparison_page(tmp_path_factory.mktemp("x"), name))
    assert len(hrefs) == 1
    href = hrefs[0]
    assert href.startswith("./") and urlsplit(href).scheme == "" and urlsplit(href).netloc == ""
    assert [unquote(p) for p in href[2:].split("/")] == [name, "report.html"]


def test_the_javascript_controller_of_the_issue(tmp_path):
    assert _hrefs(_comparison_page(tmp_path, "javascript:alert(document.domain)")) == [
        "./javascript%3Aalert%28document.domain%29/report.html"]


@pytest.mark.parametrize("how", ["link to a file", "fifo", "directory"])
def test_plot_of_a_campaign_reads_its_table_and_traces_through_the_one_reader(tmp_path, how):
    from mjtrack.studies.campaign import report as campaign_report
    from mjtrack.studies.campaign.store import read_rows

    d = fake_run(tmp_path / "c", {"runs.csv": "sample,status\n0,ok\n"}, kind="campaign")
    assert read_rows(d / "runs.csv") == (["sample", "status"], [{"sample": "0", "status": "ok"}])
    for rel in ("runs.csv", "traces.npz"):
        _plant_read(tmp_path, d, rel, how)
    with pytest.raises(ValueError):
        _no_hang(lambda: read_rows(d / "runs.csv"))
    with pytest.raises(ConfigError, match="cannot read .*traces.npz") as exc:  # refused, not read and found damaged
        _no_hang(lambda: campaign_report._traces(d / "traces.npz"))
    assert "\n" not in str(exc.value)


# --- the ninth pass: a killed writer's temporary goes by its manifest, never whole by its mark's text ----------

STALE_CONTENT = st.lists(st.sampled_from(["mjtrack file", "mjtrack file in figures", "user file", "user file in figures",
                                          "edited mjtrack file", "symlink out", "user directory"]),
                         max_size=4, unique=True)


def _stale_temp(tmp_path: Path, target: Path, planted: bool, content: list[str]) -> tuple[Path, list[Path]]:
    """A temporary beside ``target`` whose writer is dead: made by mjtrack (``planted`` False) or by hand,
    with a mark naming this host and a dead pid; returns it and the user's things in it."""
    import socket

    if planted:
        tmp = target.parent / f".{target.name}{rundir._TMP_INFIX}keep"
        tmp.mkdir(parents=True)
        rec = {"mjtrack": "partial", "host": socket.gethostname()}
    else:
        tmp = rundir.make_temp(target)
    kept = []
    for what in content:
        if what.startswith("mjtrack file") or what == "edited mjtrack file":
            rel = {"mjtrack file": "log.csv", "mjtrack file in figures": "figures/a.png"}.get(what, "summary.json")
            files.write(tmp, rel, "mjtrack's\n") if not planted else (tmp / rel).parent.mkdir(exist_ok=True)
            if planted:
                (tmp / rel).write_text("mjtrack's\n")  # by hand: listed nowhere
                kept.append(tmp / rel)
            if what == "edited mjtrack file":
                (tmp / rel).write_text("the user's now\n")
                kept.append(tmp / rel)
        elif what.startswith("user file"):
            p = tmp / ("figures/mine.csv" if what.endswith("figures") else "measurements.csv")
            p.parent.mkdir(exist_ok=True)
            p.write_text("a week of measurements\n")
            kept.append(p)
        elif what == "symlink out":
            (tmp / "link").symlink_to(tmp_path / "outside" / "victim.txt")
            kept.append(tmp / "link")
        else:
            (tmp / "data").mkdir()
            (tmp / "data" / "x").write_text("x")
            kept.append(tmp / "data" / "x")
    if not planted:  # what the writes listed in it
        rec = json.loads((tmp / files.PARTIAL_MARK).read_text())
    (tmp / files.PARTIAL_MARK).write_text(json.dumps({**rec, "pid": 2 ** 22 + 1}))  # past pid_max: dead
    return tmp, kept


@SETTINGS
@given(planted=st.booleans(), content=STALE_CONTENT, inside=st.booleans())
def test_a_stale_temporary_loses_only_what_its_manifest_lists(tmp_path_factory, planted, content, inside):
    # The ninth pass: shared/.results.mjtrack-tmp.keep/, a .mjtrack-partial naming this host and a dead pid beside
    # a user's file, was removed whole (rmtree) by the next run beside it; so was one inside a run replaced by --force.
    tmp_path = tmp_path_factory.mktemp("s")
    (tmp_path / "outside").mkdir()
    (tmp_path / "outside" / "victim.txt").write_text("precious\n")
    d = fake_run(tmp_path / "d", RUN_FILES) if inside else None
    tmp, kept = _stale_temp(tmp_path, (d or tmp_path) / "results", planted, content)
    assert rundir._stale(tmp)
    if inside:
        assert rundir.foreign(d) is None  # a killed writer's temporary: --force may replace the run
        files.remove_owned(d, rundir._stale_at)
    else:
        rundir.clean_stale(tmp_path / "results")
    assert all(os.path.lexists(p) and (p.is_symlink() or p.read_text() != "mjtrack's\n" or planted) for p in kept)
    assert (tmp_path / "outside" / "victim.txt").read_text() == "precious\n"
    assert tmp.exists() == bool(kept)  # with nothing but what mjtrack wrote, it goes whole


def test_the_planted_temporary_of_the_issue_keeps_the_users_file(tmp_path):
    tmp, kept = _stale_temp(tmp_path, tmp_path / "shared" / "results", True, ["user file"])
    assert rundir.clean_stale(tmp_path / "shared" / "results") == []
    assert kept[0].read_text() == "a week of measurements\n"


@pytest.mark.physics  # the campaign of two 0.1 s runs above, once; then --resume on copies
@pytest.mark.parametrize("name", ["runs.csv", "traces.bin"])
@pytest.mark.parametrize("how", ["fifo", "link to a file", "directory"])
def test_resume_reads_the_table_and_traces_through_the_one_reader(a_campaign, tmp_path, capsys, name, how):
    # The ninth pass: a FIFO in place of runs.csv or traces.bin blocked --resume until a signal.
    out = tmp_path / "o"
    shutil.copytree(a_campaign / "o", out, symlinks=True)
    _plant_read(tmp_path, out, name, how)
    code, _, err = _no_hang(lambda: run_cli(["campaign", str(a_campaign / "c.toml"), "--out", str(out), "--resume",
                                             "--workers", "1", "--quiet"], capsys), 60)
    assert code == 2 and len(err.strip().splitlines()) == 1 and f"cannot read {out / name}" in err, err
    assert SECRET.decode() not in err


@pytest.mark.physics  # the 0.2 s run above, rendered on copies in tiny frames
@pytest.mark.parametrize("isolation", ["none", "process"])
def test_render_of_a_handed_directory_imports_no_controller_it_names(a_real_run, tmp_path, capsys, monkeypatch,
                                                                     isolation):
    # The tenth pass: render built the scenario it was handed, controller included; with isolation "none" the
    # directory's own module ran in mjtrack's process. render reads the vehicle and the timing alone.
    d = tmp_path / "run"
    shutil.copytree(a_real_run, d, symlinks=True)
    marker = tmp_path / "imported"
    (tmp_path / "mods").mkdir()
    (tmp_path / "mods" / "ctl_planted.py").write_text(f"open({str(marker)!r}, 'w').close()\n"
                                                     "class C:\n    def reset(self): pass\n")
    monkeypatch.syspath_prepend(str(tmp_path / "mods"))
    text = (d / "scenario.toml").read_text()
    head, _, rest = text.partition("[controller]")
    rest = rest[rest.index("\n["):] if "\n[" in rest else ""
    (d / "scenario.toml").write_text(f'{head}[controller]\ntype = "python"\ntarget = "ctl_planted:C"\n'
                                     f'isolation = "{isolation}"\n{rest}')
    rehash(d, "scenario.toml")
    code, out, err = run_cli(["render", str(d), "--video", str(tmp_path / "v.gif"), "--size", "32x24", "--quiet"],
                             capsys)
    assert code == 0, err
    assert not marker.exists() and "ctl_planted" not in sys.modules and (tmp_path / "v.gif").is_file()


@pytest.mark.physics
@pytest.mark.parametrize("command", ["plot", "render"])
def test_a_frames_file_whose_header_claims_more_than_it_holds_is_one_line(a_real_run, tmp_path, capsys, command):
    # The tenth pass: a 128-byte frames.npy claiming shape (2^42, 8) made np.load allocate 256 TiB first, and
    # plot and render ended in a MemoryError's traceback.
    import io

    import numpy as np

    d = tmp_path / "run"
    shutil.copytree(a_real_run, d, symlinks=True)
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (2 ** 42, 8)})
    (d / "frames.npy").write_bytes(buf.getvalue())
    rehash(d, "frames.npy")
    extra = ["--video", str(tmp_path / "v.gif"), "--size", "32x24"] if command == "render" else []
    code, _, err = run_cli([command, str(d), *extra], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "claims shape" in err, err


@pytest.mark.physics
def test_render_refuses_a_scenario_that_links_outside_the_directory(a_real_run, tmp_path, capsys):
    # The tenth pass: read_run's check followed the link, and render read and drew the file it pointed to.
    d = tmp_path / "run"
    shutil.copytree(a_real_run, d, symlinks=True)
    outside = tmp_path / "elsewhere.toml"
    outside.write_bytes((d / "scenario.toml").read_bytes())
    (d / "scenario.toml").unlink()
    (d / "scenario.toml").symlink_to(outside)
    code, _, err = run_cli(["render", str(d), "--video", str(tmp_path / "v.gif"), "--size", "32x24"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "scenario.toml" in err, err
    assert not (tmp_path / "v.gif").exists()


@pytest.mark.physics  # the 0.2 s run above, rendered on copies
@pytest.mark.parametrize("end, duration", [(2.5e6, 3e6), (2.5e299, 1e308), (1e308, 1e308)], ids=["5e6 frames", "2.5e299 s", "1e308 s"])
def test_render_counts_the_frames_of_the_log_it_renders_not_the_scenarios_duration(a_real_run, tmp_path, capsys,
                                                                                  end, duration):
    # The twelfth pass: MAX_FRAMES was checked on scenario.toml's 0.2 s, the frames cut from the log's last time:
    # a log and summary.json saying 2.5e6 s hung rendering 5e6 frames; 1e308 s was a ValueError traceback.
    d = tmp_path / "run"
    shutil.copytree(a_real_run, d, symlinks=True)
    lines = (d / "log.csv").read_text().splitlines()
    rows = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
    rows[:, 0] = np.linspace(0.0, end, len(rows))
    (d / "log.csv").write_text("\n".join([lines[0], *(",".join(repr(float(x)) for x in r) for r in rows)]) + "\n")
    summary = json.loads((d / "summary.json").read_text())
    (d / "summary.json").write_text(json.dumps({**summary, "duration_s": duration}))
    (d / "frames.npy").unlink(missing_ok=True)
    for name in ("log.csv", "summary.json"):
        rehash(d, name)
    code, _, err = _no_hang(lambda: run_cli(["render", str(d), "--video", str(tmp_path / "v.gif"), "--size", "32x24",
                                             "--quiet"], capsys), seconds=120)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "frames, more than" in err, err
    assert f"{end:g} s" in err and not (tmp_path / "v.gif").exists()


# --- the eleventh pass: the cells of a table read back are text a user could have written ---------------------

@functools.cache
def _header(kind: str) -> list[str]:
    """Each kind of table's header, from a shipped file (nothing is simulated): a campaign's runs.csv, a
    falsification's and a margins search's evaluations.csv."""
    from mjtrack.studies.campaign import spec as campaign_spec
    from mjtrack.studies.campaign.store import Store
    from mjtrack.studies.falsify import spec as falsify_spec
    from mjtrack.studies.falsify.search import EvaluationStore
    from mjtrack.studies.margins import spec as margins_spec
    from mjtrack.studies.margins.search import MarginStore

    camps = ROOT / "campaigns"
    if kind == "campaign":
        return Store.columns(campaign_spec.load(camps / "hover_global.toml"))
    if kind == "falsify":
        return EvaluationStore.columns(falsify_spec.load(camps / "hover_falsify_mismatch.toml").camp)
    return MarginStore.columns(margins_spec.load(camps / "hover_margins_model.toml").camp)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(value=st.one_of(st.none(), st.booleans(), st.integers(-2 ** 70, 2 ** 70),
                       st.floats(allow_nan=True, allow_infinity=True)))
def test_every_value_the_table_writes_reads_back_as_of_its_columns_form(value):
    from mjtrack.studies.campaign.store import FORMS, fmt

    text = fmt(value)
    if value is None or isinstance(value, float):
        assert FORMS["a number"].fullmatch(text), text
    elif isinstance(value, bool):
        assert FORMS["true, false or empty"].fullmatch(text), text
    else:
        assert FORMS["an integer"].fullmatch(text) and FORMS["a number"].fullmatch(text), text


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(["campaign", "falsify", "margins"]), at=st.integers(0, 10 ** 6),
       junk=st.text(min_size=1, max_size=12).filter(lambda s: s not in ("true", "false")))
def test_a_cell_not_of_its_columns_form_is_named_at_the_one_check(kind, at, junk):
    # Pass 11: resume trusted every cell of a row whose CRC-32 held (mjtrack's own function, which anyone can
    # recompute), and "abc" in a number's column was a ValueError traceback in the report or the search.
    from mjtrack.studies.campaign.store import FORMS, KINDS, drawn_columns, malformed

    header = _header(kind)
    varied = drawn_columns(header)
    typed = [c for c in header if c not in varied and KINDS.get(c, "a number") not in ("text",)]
    column = typed[at % len(typed)]
    form = KINDS.get(column, "a number")
    good = {"an integer": "7", "a number": "0.5", "true, false or empty": "true", "status": "ok",
            "a checksum of 8 hex digits": "0123abcd"}
    row = [good[KINDS.get(c, "a number")] if c in typed else "x" for c in header]
    assert malformed(header, row, varied) is None
    # what float() or int() would take, yet fmt never writes: each is refused, whatever the generated text
    for bad in ("abc", "1_0", " 1", "NaN", "0x10", "１", "True", *([junk] if form == "status" or not
                                                                   FORMS[form].fullmatch(junk) else [])):
        row[header.index(column)] = bad
        assert malformed(header, row, varied).startswith(f"{column} ("), bad


@pytest.mark.physics
def test_resume_drops_a_row_with_a_cell_not_of_its_form_and_plot_names_it(a_campaign, tmp_path, capsys):
    import csv

    from mjtrack.studies.campaign.store import _line, checksum

    for column in ("final_position_error_m", "theorem1.time_to_epsilon_s", "theorem1.holds"):
        out = tmp_path / column
        shutil.copytree(a_campaign / "o", out, symlinks=True)
        rows = list(csv.reader(open(out / "runs.csv", newline="")))
        h = rows[0]
        rows[1][h.index(column)] = "abc"
        rows[1][h.index("row_crc32")] = checksum(rows[1], h)  # the checksum holds: the cell is still not a value
        (out / "runs.csv").write_text("".join(_line(r) for r in rows))
        rehash(out, "runs.csv")
        code, _, err = run_cli(["plot", str(out)], capsys)
        assert code == 2 and len(err.strip().splitlines()) == 1 and f"line 2: its {column} must be" in err, err
        code, _, err = run_cli(["campaign", str(a_campaign / "c.toml"), "--out", str(out), "--resume", "--workers",
                                "1", "--quiet"], capsys)
        assert code == 0 and "Traceback" not in err and "1 rows with a cell not of its column's form" in err, err
        again = list(csv.reader(open(out / "runs.csv", newline="")))
        assert again[1][h.index(column)] != "abc" and len(again) == 3  # its sample ran again


@pytest.fixture(scope="module")
def a_falsification(tmp_path_factory):
    where = tmp_path_factory.mktemp("fz")
    (where / "f.toml").write_text(f'name = "fz"\nscenario = "{SCENARIOS / "hovercraft_unicycle.toml"}"\nseed = 11\n'
                                  '[set]\nduration = 0.2\n[vary]\n"controller.model.damping_scale" = '
                                  '{ uniform = [0.4, 2.5] }\n[falsify]\nobjective = "theorem1.error_bound"\n'
                                  'budget = 3\ntrials = 1\noptimizer = "random"\n')
    code = subprocess.run([sys.executable, "-m", "mjtrack", "falsify", str(where / "f.toml"), "--out",
                           str(where / "o"), "--workers", "1", "--quiet", "--no-report"], capture_output=True,
                          text=True, timeout=600, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert code.returncode == 0, code.stderr
    return where


@pytest.mark.physics
@pytest.mark.parametrize("status", ["error", "timeout", "invalid"])
def test_a_row_that_says_it_was_not_judged_never_falsifies_whatever_its_robustness_cells(
        a_falsification, tmp_path, capsys, status):
    # Pass 11: the search read the row's robustness cell, not its status: a resumed "error" row with -1 there
    # falsified the trial, and its witness was a run with no verdict.
    import csv

    from mjtrack.studies.campaign.store import _line, checksum

    out = tmp_path / "o"
    shutil.copytree(a_falsification / "o", out, symlinks=True)
    rows = list(csv.reader(open(out / "evaluations.csv", newline="")))
    h = rows[0]
    for c in ("robustness", "theorem1.error_bound.robustness"):
        rows[1][h.index(c)] = "-1.0"
    rows[1][h.index("status")] = status
    rows[1][h.index("row_crc32")] = checksum(rows[1], h)
    (out / "evaluations.csv").write_text("".join(_line(r) for r in rows))
    code, _, err = run_cli(["falsify", str(a_falsification / "f.toml"), "--out", str(out), "--resume", "--workers",
                            "1", "--quiet", "--no-report"], capsys)
    assert code == 0 and "Traceback" not in err, err
    record = json.loads((out / "falsify.json").read_text())
    assert not record["per_trial"][0]["falsified"] and record["per_trial"][0]["robustness_min"] > 0


def _forged(a_falsification, tmp_path, cells: dict) -> Path:
    """A copy of the falsification whose first row says ``cells``, its checksum made to hold."""
    import csv

    from mjtrack.studies.campaign.store import _line, checksum

    out = tmp_path / "o"
    shutil.copytree(a_falsification / "o", out, symlinks=True)
    rows = list(csv.reader(open(out / "evaluations.csv", newline="")))
    h = rows[0]
    for c, v in cells.items():
        rows[1][h.index(c)] = v
    rows[1][h.index("row_crc32")] = checksum(rows[1], h)
    (out / "evaluations.csv").write_text("".join(_line(r) for r in rows))
    return out


@pytest.mark.physics
@pytest.mark.parametrize("cells", [
    {"theorem1.error_bound.robustness": "-1.0"},  # the twelfth pass: holds true, margin_min 0.33, robustness -1
    {"theorem1.error_bound.holds": "false"},
    {"theorem1.error_bound.margin_min": "-0.5"},
    {"theorem1.decay.robustness": "-1.0"},
    {"theorem1.holds": "false"},
    {"theorem1.bounded": "false"},
], ids=["robustness", "holds", "margin_min", "decay robustness", "theorem1.holds", "bounded"])
def test_resume_drops_a_row_whose_theorem1_cells_disagree_with_each_other(a_falsification, tmp_path, capsys, cells):
    # The twelfth pass: a resumed ok row saying its error bound held (margin 0.33) with robustness -1 falsified
    # the trial: the search reads the robustness cell alone.
    out = _forged(a_falsification, tmp_path, cells)
    code, _, err = run_cli(["falsify", str(a_falsification / "f.toml"), "--out", str(out), "--resume", "--workers",
                            "1", "--quiet", "--no-report"], capsys)
    assert code == 0 and "1 rows whose Theorem 1 cells disagree with each other" in err, err
    record = json.loads((out / "falsify.json").read_text())
    assert not record["per_trial"][0]["falsified"] and record["per_trial"][0]["robustness_min"] > 0


def test_the_rows_of_real_runs_agree_with_themselves(a_falsification):
    import csv

    from mjtrack.studies.campaign.store import theorem1_disagrees

    rows = list(csv.reader(open(a_falsification / "o" / "evaluations.csv", newline="")))
    assert len(rows) > 2 and not any(theorem1_disagrees(rows[0], r) for r in rows[1:])


@pytest.mark.physics
def test_a_witness_whose_rerun_is_not_its_row_falsifies_nothing(a_falsification, tmp_path, capsys):
    # The twelfth pass: the worst trial's rerun said bit_identical false, and falsify.json still counted the trial
    # falsified on its row. Here every cell of the row agrees with the others (the row passes resume's checks).
    forged = {"robustness": "-1.0", "theorem1.error_bound.robustness": "-1.0", "theorem1.error_bound.holds": "false",
              "theorem1.error_bound.margin_min": "-0.5", "theorem1.holds": "false"}
    out = _forged(a_falsification, tmp_path, forged)
    code, _, err = run_cli(["falsify", str(a_falsification / "f.toml"), "--out", str(out), "--resume", "--workers",
                            "1", "--quiet", "--no-report"], capsys)
    assert code == 0 and "disagree" not in err, err
    record = json.loads((out / "falsify.json").read_text())
    trial = record["per_trial"][0]
    assert record["worst_rerun"]["bit_identical"] is False and trial["robustness_min"] == -1.0
    assert not trial["falsified"] and "reran to robustness" in trial["not_reproduced"]
    assert record["falsified_trials"] == 0 and record["falsification_rate"] == 0.0
    assert record["simulations_mean"] is None


@settings(max_examples=400, deadline=None)
@given(name=st.one_of(st.text(max_size=80), st.from_regex(r"[A-Za-z0-9_.\[\]/-]{1,70}", fullmatch=True)))
def test_a_margins_direction_name_is_a_file_name_inside_its_directory_or_refused(tmp_path_factory, name):
    # Pass 11: "../../escape", a NUL or 300 bytes were accepted, the whole search ran, and then writing
    # witnesses/NAME-held.toml was a traceback (or an rc 3 that every --resume repeated).
    from mjtrack.studies.margins.spec import NAME

    if NAME.fullmatch(name):
        d = tmp_path_factory.mktemp("w")
        f = d / f"{name}-held.toml"
        assert f.parent == d and f.name == f"{name}-held.toml" and len(f.name.encode()) < 255
        f.write_text("x")
        assert [p.name for p in d.iterdir()] == [f.name]


@pytest.mark.parametrize("name", ["../../escape", "a\\u0000b", "x" * 300, ".hidden", "a/b", "-x"])
def test_a_bad_margins_direction_name_is_one_line_before_anything_runs(tmp_path, capsys, name):
    f = tmp_path / "m.toml"
    f.write_text(f'name = "m"\nscenario = "{SCENARIOS / "hovercraft_unicycle.toml"}"\n[margins]\n'
                 'objective = "theorem1.error_bound"\ntolerance = 0.5\n[margins.directions]\n'
                 f'"{name}" = {{ key = "controller.model.damping_scale", from = 1.0, to = 0.2 }}\n')
    code, _, err = run_cli(["margins", str(f), "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "margins.directions." in err, err
    assert not (tmp_path / "o").exists()


TIME_DAMAGE = {"nan": lambda t: np.full_like(t, np.nan), "inf at the end": lambda t: np.r_[t[:-1], np.inf],
               "backwards": lambda t: t[::-1], "before 0": lambda t: t - 1.0, "1e308": lambda t: np.full_like(t, 1e308),
               "past the duration": lambda t: 2 * t + 1.0}


@pytest.mark.physics  # the 0.2 s run above, then plot and render on copies
@pytest.mark.parametrize("command", ["plot", "render"])
@pytest.mark.parametrize("where", ["log.csv", "frames.npy"])
@pytest.mark.parametrize("damage", sorted(TIME_DAMAGE))
def test_a_handed_over_time_column_that_is_not_a_runs_is_one_line(a_real_run, tmp_path, capsys, command, where,
                                                                  damage):
    # Pass 11: t = NaN was a ValueError in render's frame count, t = 1e308 an OverflowError there and
    # matplotlib's "arange: cannot compute length" in plot: read_log took any numbers.
    d = tmp_path / "run"
    shutil.copytree(a_real_run, d, symlinks=True)
    if where == "log.csv":
        lines = (d / "log.csv").read_text().splitlines()
        rows = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
        rows[:, 0] = TIME_DAMAGE[damage](rows[:, 0])
        (d / "log.csv").write_text("\n".join([lines[0], *(",".join(repr(float(x)) for x in r) for r in rows)]) + "\n")
    else:
        frames = np.random.default_rng(0).normal(size=(4, 2 + 2 + 3))
        frames[:, 0] = TIME_DAMAGE[damage](np.linspace(0.0, 0.2, 4))
        np.save(d / "frames.npy", frames)
    rehash(d, where)
    before = sorted(p.name for p in (d / "figures").iterdir())
    extra = ["--video", str(tmp_path / "v.gif"), "--size", "32x24"] if command == "render" else []
    code, _, err = run_cli([command, str(d), *extra], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "time column" in err and where in err, err
    assert sorted(p.name for p in (d / "figures").iterdir()) == before and not (tmp_path / "v.gif").exists()


# --- the twelfth pass: what plot reads of a campaign directory handed over ------------------------------------

TRACE_DAMAGE = {"fewer points in e": lambda d: d.update(e=d["e"][:, :10]),
                "samples of text": lambda d: d.update(sample=np.array(["a"] * len(d["sample"]))),
                "no points": lambda d: d.update(t=d["t"][:, :0], e=d["e"][:, :0], V3=d["V3"][:, :0])}


@pytest.mark.physics  # the campaign above, then plot on copies
@pytest.mark.parametrize("damage", sorted(TRACE_DAMAGE) + ["meta {}", "meta without scenario", "epsilon 1e200"])
def test_plot_of_a_campaign_with_damaged_traces_or_record_is_one_line_or_a_figure(a_campaign, tmp_path, capsys,
                                                                                  damage):
    # Pass 12: traces of unequal points, text samples or no points, a campaign-meta.json without its keys, and
    # an epsilon of 1e200 (whose square overflows a Python float) were tracebacks.
    import csv

    from mjtrack.studies.campaign.store import _line, checksum

    out = tmp_path / "o"
    shutil.copytree(a_campaign / "o", out, symlinks=True)
    if damage in TRACE_DAMAGE:
        with np.load(out / "traces.npz") as npz:
            d = {k: npz[k] for k in npz.files}
        TRACE_DAMAGE[damage](d)
        np.savez(out / "traces.npz", **d)
        want = "traces.npz is damaged"
    elif damage.startswith("meta"):
        meta = json.loads((out / "campaign-meta.json").read_text())
        (out / "campaign-meta.json").write_text(json.dumps({} if damage == "meta {}" else
                                                           {k: v for k, v in meta.items() if k != "scenario"}))
        want = "campaign-meta.json lacks"
    else:
        rows = list(csv.reader(open(out / "runs.csv", newline="")))
        h = rows[0]
        for r in rows[1:]:
            r[h.index("theorem1.epsilon_m")] = "1e200"
            r[h.index("row_crc32")] = checksum(r, h)
        (out / "runs.csv").write_text("".join(_line(r) for r in rows))
        want = None
    for name in ("traces.npz", "campaign-meta.json", "runs.csv"):
        rehash(out, name)
    code, _, err = run_cli(["plot", str(out)], capsys)
    assert "Traceback" not in err, err
    if want is None:
        assert code == 0, err
    else:
        assert code == 2 and len(err.strip().splitlines()) == 1 and want in err, err
