"""The eighteenth hostile pass's findings, each closed where its class passes.

1-2. A resume ran its samples where a listed directory (figures/, witnesses/) was a file or a FIFO, or a listed
     record was missing, and only then refused (or wrote it anew). It checks every entry of the manifest it
     would rewrite or read back against what is there first (``files.check_as_listed``).
3.   A user's JSON at ``.mjtrack-run`` beside a video was taken as a run's manifest: the video listed nowhere, or
     the user's file rewritten (``files.loose_mark_refusal`` reads both names).
4.   report.html kept the command that replays an edited witness (``report._replay`` checks what it names).
5.   A link or a directory at the campaign's lock was a traceback.
6.   ``--video v/new/../clip.gif`` beside a user's ``.mjtrack-files`` was refused only after the run.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mjtrack.outputs import files
from mjtrack.studies.campaign.store import LOCK

from conftest import ROOT, SCENARIOS, run_cli
from test_hostile_outputs import a_campaign, a_real_run  # noqa: F401  (fixtures)
from test_hostile_pass17 import MARKS, SETTINGS, _listed_but_the_lock, _plant, _video_refused, snapshot

FILE_PLANTS = ["edited", "link", "fifo", "directory", "missing"]
DIR_PLANTS = ["a file", "link", "fifo", "missing"]


def _plant_any(p, how: str) -> None:
    if how == "missing":
        shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()
    elif how == "a file":
        shutil.rmtree(p)
        p.write_bytes(b"the user's own")
    else:
        _plant(p, how)


@pytest.fixture(scope="module")
def a_search(tmp_path_factory):
    """A falsification of 3 runs with its report and witnesses, and the command that resumes it."""
    where = tmp_path_factory.mktemp("fz")
    (where / "f.toml").write_text(f'name = "fz"\nscenario = "{SCENARIOS / "hovercraft_unicycle.toml"}"\nseed = 3\n'
                                  '[set]\nduration = 0.1\n[vary]\n"controller.model.damping_scale" = '
                                  '{ uniform = [0.4, 2.5] }\n[falsify]\nobjective = "theorem1.error_bound"\n'
                                  'budget = 3\ntrials = 1\noptimizer = "random"\n')
    got = subprocess.run([sys.executable, "-m", "mjtrack", "falsify", str(where / "f.toml"), "--out",
                          str(where / "o"), "--workers", "1", "--quiet"], capture_output=True, text=True, timeout=600,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert got.returncode == 0, got.stderr
    return where


@pytest.mark.physics  # a campaign and a falsification, once; then --resume on copies
@SETTINGS
@given(data=st.data(), kind=st.sampled_from(["campaign", "falsify"]), drop_a_row=st.booleans())
def test_a_resume_runs_nothing_where_an_entry_it_rewrites_is_not_there_as_listed(  # noqa: F811
        a_campaign, a_search, tmp_path_factory, capsys, data, kind, drop_a_row):  # noqa: F811
    src, toml, table = (a_campaign, "c.toml", "runs.csv") if kind == "campaign" else (a_search, "f.toml",
                                                                                      "evaluations.csv")
    listed = files.entries(json.loads((src / "o" / files.RUN_MARK).read_text()))
    entries = sorted(rel for rel, v in listed.items() if v != files.RUN and rel not in (table, "traces.bin", LOCK))
    rel = data.draw(st.sampled_from(entries))
    how = data.draw(st.sampled_from(DIR_PLANTS if listed[rel] == files.DIR else FILE_PLANTS))
    where = tmp_path_factory.mktemp("r")
    out = where / "o"
    shutil.copytree(src / "o", out, symlinks=True)
    if drop_a_row:  # so that the resume has a sample to run, which it must not
        rows = (out / table).read_text().splitlines(keepends=True)
        (out / table).write_text("".join(rows[:-1]))
    _plant_any(out / rel, how)
    before, listed_before = snapshot(where), _listed_but_the_lock(out)
    code, _, err = run_cli([kind, str(src / toml), "--out", str(out), "--resume", "--workers", "1", "--quiet"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and err.startswith("mjtrack: error: --resume: "), err
    assert rel.split("/")[0] in err, err
    after = snapshot(where)
    for snap in (before, after):  # the lock is this resume's, written and listed as it is taken
        snap.pop(os.path.join("o", LOCK), None)
        snap.pop(os.path.join("o", files.RUN_MARK), None)
    assert after == before and _listed_but_the_lock(out) == listed_before  # nothing run, nothing rewritten


@pytest.mark.physics
@pytest.mark.parametrize("how", ["link", "directory"])
def test_a_lock_that_is_a_link_or_a_directory_is_one_line(a_campaign, tmp_path, capsys, how):  # noqa: F811
    out = tmp_path / "o"
    shutil.copytree(a_campaign / "o", out, symlinks=True)
    _plant(out / LOCK, how)
    before = snapshot(tmp_path)
    code, _, err = run_cli(["campaign", str(a_campaign / "c.toml"), "--out", str(out), "--resume", "--workers", "1",
                            "--quiet"], capsys)
    assert code == 2 and err.strip().splitlines() == [err.strip()] and f"{out / LOCK} cannot be taken" in err, err
    assert snapshot(tmp_path) == before


RUN_MARKS = {"JSON of the user's": b"{}\n", "the user's notes with files": b'{"my": "notes", "files": {}}\n',
             "a kind that is no string": b'{"mjtrack": 1, "files": {}}\n', "text": b"notes\n"}


@SETTINGS
@given(what=st.sampled_from(sorted(RUN_MARKS) + ["link", "fifo", "directory"]))
def test_no_run_is_made_where_a_run_mark_beside_its_video_is_not_mjtracks(tmp_path_factory, capsys, what):
    where = tmp_path_factory.mktemp("v")
    _video_refused(where, capsys, what, ["run", str(SCENARIOS / "hovercraft_unicycle.toml"), "--out",
                                         str(where / "new"), "--set", "duration=0.05"], name=files.RUN_MARK,
                   marks=RUN_MARKS)


@SETTINGS
@given(what=st.sampled_from(sorted(MARKS)), hops=st.integers(1, 3))
def test_a_video_path_through_a_directory_still_to_be_made_is_checked_where_it_resolves(tmp_path_factory, capsys,
                                                                                         what, hops):
    where = tmp_path_factory.mktemp("v")
    video = "v/" + "/".join(f"new{i}" for i in range(hops)) + "/.." * hops + "/clip.gif"
    _video_refused(where, capsys, what, ["run", str(SCENARIOS / "hovercraft_unicycle.toml"), "--out",
                                         str(where / "new"), "--set", "duration=0.05"], video=video)


@pytest.mark.physics
def test_a_report_gives_no_command_that_replays_a_file_edited_since_mjtrack_wrote_it(a_search, a_real_run,  # noqa: F811
                                                                                      tmp_path, capsys):
    out = tmp_path / "o"
    shutil.copytree(a_search / "o", out, symlinks=True)
    witness = json.loads((out / "falsify.json").read_text())["per_trial"][0]["witness"]
    code, _, err = run_cli(["report", str(out)], capsys)
    assert code == 0 and str(out / witness) in (out / "report.html").read_text(), err
    with open(out / witness, "a") as f:
        f.write("# the user's\n")
    code, _, err = run_cli(["report", str(out)], capsys)
    assert code == 0 and f"left out the command that replays {out / witness}: was changed" in err, err
    assert str(out / witness) not in (out / "report.html").read_text()

    run = tmp_path / "run"  # a run's own rerun likewise
    shutil.copytree(a_real_run, run, symlinks=True)
    with open(run / "scenario.toml", "a") as f:
        f.write("# the user's\n")
    code, _, err = run_cli(["report", str(run)], capsys)
    assert code == 0 and "left out the command that replays" in err, err
    assert f"mjtrack run {run / 'scenario.toml'}" not in (run / "report.html").read_text()


@pytest.mark.parametrize("how", DIR_PLANTS)
def test_a_directory_listed_with_nothing_in_it_is_checked_as_a_directory(tmp_path, how):
    # a listed directory whose files are not listed (none, or none yet) is checked itself, not only on their way
    (tmp_path / "figures").mkdir()
    files.check_as_listed(tmp_path, {"figures": files.DIR})
    _plant_any(tmp_path / "figures", how)
    with pytest.raises(files.UnsafeOutput, match="figures"):
        files.check_as_listed(tmp_path, {"figures": files.DIR})
