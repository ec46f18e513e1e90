"""The seventeenth hostile pass's findings, each closed where its class passes.

1. ``--resume`` replaced an edited campaign.json or traces.npz without a word, and with a link planted at one it
   simulated, then refused to write it. Every file a resume rewrites is checked before it runs anything
   (``campaign._check_redrawn``); only the stores, repaired row by row, are exempt.
2. A link, a FIFO or a directory at ``.mjtrack-files`` beside ``--video``: the run was simulated and written, then
   exit 2 with the video listed nowhere. 3. A user's own file there was replaced by mjtrack's list. What is at
   that name is checked before the run (``rundir._check_loose_mark``) and again as the list is written
   (``files.loose_mark_refusal``): absent, or mjtrack's own list, or refused.
"""

from __future__ import annotations

import json
import os
import shutil

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mjtrack.outputs import files
from mjtrack.studies.campaign.store import LOCK

from conftest import SCENARIOS, needs_gl, run_cli
from test_hostile_outputs import a_campaign, a_real_run  # noqa: F401  (fixtures)

def snapshot(root) -> dict[str, str]:
    """Every entry below ``root``, never followed or opened unless a regular file (a FIFO is planted here)."""
    import hashlib
    import stat

    out = {}
    for here, dirs, names in os.walk(root):
        for n in [*dirs, *names]:
            p = os.path.join(here, n)
            st_ = os.lstat(p)
            out[os.path.relpath(p, root)] = (hashlib.sha256(open(p, "rb").read()).hexdigest()
                                             if stat.S_ISREG(st_.st_mode) else stat.filemode(st_.st_mode))
    return out


SETTINGS = settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _plant(p, how: str) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p)
    elif os.path.lexists(p):
        p.unlink()
    if how == "edited":
        p.write_bytes(b"the user's own")
    elif how == "link":
        (p.parent.parent / "elsewhere").write_bytes(b"outside")
        p.symlink_to(p.parent.parent / "elsewhere")
    elif how == "fifo":
        os.mkfifo(p)
    else:
        p.mkdir()




def _listed_but_the_lock(out) -> dict:
    rec = json.loads((out / files.RUN_MARK).read_text())
    rec["files"].pop(LOCK, None)
    return rec


# The resume's property, over every entry, plant and kind of directory, is in test_hostile_pass18.py.


@pytest.mark.physics
def test_a_resume_rewrites_its_records_as_mjtrack_wrote_them(a_campaign, tmp_path, capsys):  # noqa: F811
    out = tmp_path / "o"
    shutil.copytree(a_campaign / "o", out, symlinks=True)
    rows = (out / "runs.csv").read_text().splitlines(keepends=True)
    (out / "runs.csv").write_text("".join(rows[:-1]))  # a store cut short, as by a crash: repaired, not refused
    code, _, err = run_cli(["campaign", str(a_campaign / "c.toml"), "--out", str(out), "--resume", "--workers", "1",
                            "--quiet"], capsys)
    assert code == 0, err
    assert json.loads((out / "campaign.json").read_text())["completed"] == 2


MARKS = {"the user's notes": b"my own notes\n", "JSON of the user's": b'{"files": {}}\n',
         "a run's mark": b'{"mjtrack": "run", "files": {}}\n', "a list of names": b'{"mjtrack": "files", "files": ["a"]}\n',
         "empty": b""}


def _video_refused(where, capsys, what, args, name=files.FILES_MARK, video="v/clip.gif", marks=None):
    marks = MARKS if marks is None else marks
    (where / "v").mkdir()
    mark = where / "v" / name
    if what in marks:
        mark.write_bytes(marks[what])
    else:
        _plant(mark, what)
    before = snapshot(where)
    code, out, err = run_cli([*args, "--video", str(where / video), "--size", "32x24"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert f"refusing to list a video in {mark.parent}: {mark.name} there is" in err, err
    assert snapshot(where) == before  # no run directory, no video, the list as it was


WHATS = sorted(MARKS) + ["link", "fifo", "directory"]


@SETTINGS
@given(what=st.sampled_from(WHATS))
def test_no_run_is_made_where_the_list_beside_its_video_is_not_mjtracks(tmp_path_factory, capsys, what):
    where = tmp_path_factory.mktemp("v")
    _video_refused(where, capsys, what, ["run", str(SCENARIOS / "hovercraft_unicycle.toml"), "--out",
                                         str(where / "new"), "--set", "duration=0.05"])


@pytest.mark.physics  # a 0.2 s run, once, then render from copies
@SETTINGS
@given(what=st.sampled_from(WHATS))
def test_no_video_is_rendered_where_the_list_beside_it_is_not_mjtracks(a_real_run, tmp_path_factory, capsys,  # noqa: F811
                                                                       what):
    where = tmp_path_factory.mktemp("v")
    shutil.copytree(a_real_run, where / "run", symlinks=True)
    _video_refused(where, capsys, what, ["render", str(where / "run")])


@needs_gl
@pytest.mark.physics
def test_a_second_video_beside_mjtracks_list_is_listed_in_it(a_real_run, tmp_path, capsys):  # noqa: F811
    for name in ("a.gif", "b.gif"):
        code, _, err = run_cli(["render", str(a_real_run), "--video", str(tmp_path / name), "--size", "32x24"], capsys)
        assert code == 0, err
    listed = files.entries(json.loads((tmp_path / files.FILES_MARK).read_text()))
    assert set(listed) == {"a.gif", "b.gif"} and files.owned(tmp_path, "a.gif") and files.owned(tmp_path, "b.gif")


@pytest.mark.parametrize("what", WHATS)
def test_the_writer_never_writes_the_list_over_what_is_not_mjtracks(tmp_path, what):
    # the second door: what the check before the run saw can change before the list is written
    mark = tmp_path / files.FILES_MARK
    if what in MARKS:
        mark.write_bytes(MARKS[what])
    else:
        _plant(mark, what)
    before = snapshot(tmp_path)
    with pytest.raises(files.UnsafeOutput, match=r"refusing to write .*\.mjtrack-files"):
        files.record(tmp_path, {"clip.gif": "0" * 64}, loose=True)
    assert snapshot(tmp_path) == before
