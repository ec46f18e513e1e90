"""A nested run is mjtrack's only while it is the run its parent listed (pass 20).

A campaign's ``runs/<i>/`` and a comparison's controller runs are entries ``run:<id>`` of the parent's
manifest, where ``id`` is the one the nested run's own manifest was written with. ``--force`` deleted a
user's marked run moved in at ``runs/0``: the entry said only ``run``, and any valid nested manifest vouched
for itself. Here the slot is filled in every way generated: the run itself (or a copy of it, id and all) is
mjtrack's; another marked run, a forged or missing id, an unmarked directory, a link, is not, for the
three readers of the entry: ``rundir.foreign`` (what ``--force`` refuses), ``files.remove_owned`` (what it
deletes) and ``files.owned`` (what plot, render and report draw from).
"""

import json
import os
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from mjtrack.outputs import files, rundir

from test_hostile_outputs import fake_run

FILES = {"summary.json": "{}\n", "log.csv": "t,x\n0,1\n"}


def _parent(root: Path) -> Path:
    """A published parent whose temporary held a nested run at ``runs/0``, as a comparison's is made."""
    tmp = rundir.make_temp(root / "parent")
    files.write(tmp, "record.json", "{}\n")
    nested = tmp / "runs" / "0"
    nested.mkdir(parents=True)
    for rel, text in FILES.items():
        files.write(nested, rel, text)
    rundir.mark_run(nested)
    rundir.mark_run(tmp, kind="campaign")
    rundir.publish(tmp, root / "parent", force=False, kind="campaign")
    return root / "parent"


def _fill(slot: Path, how: str, root: Path) -> bool:
    """Put ``how`` at the nested run's place; whether it is still the run the parent listed."""
    if how == "as it was":
        return True
    if how == "a copy of itself":
        shutil.copytree(slot, root / "copy")
        shutil.rmtree(slot)
        shutil.copytree(root / "copy", slot)
        return True
    saved = root / "saved"
    shutil.move(slot, saved)
    if how == "another run moved in":
        fake_run(root / "other", {"summary.json": '{"scenario": "mine"}\n'})
        shutil.move(root / "other", slot)
    elif how in ("its manifest with a forged id", "its manifest without an id"):
        shutil.copytree(saved, slot)
        mark = json.loads((slot / files.RUN_MARK).read_text())
        if how.endswith("forged id"):
            mark["id"] = "0" * 32
        else:
            del mark["id"]
        (slot / files.RUN_MARK).write_text(json.dumps(mark) + "\n")
    elif how == "an unmarked directory":
        shutil.copytree(saved, slot)
        (slot / files.RUN_MARK).unlink()
    elif how == "a link to it":
        slot.symlink_to(saved, target_is_directory=True)
    return False


HOWS = ("as it was", "a copy of itself", "another run moved in", "its manifest with a forged id",
        "its manifest without an id", "an unmarked directory", "a link to it")


@settings(max_examples=40, deadline=None)
@given(how=st.sampled_from(HOWS), reader=st.sampled_from(("foreign", "remove_owned", "owned")))
def test_a_nested_run_is_mjtracks_only_while_it_is_the_run_listed(how, reader):
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        parent = _parent(root)
        slot = parent / "runs" / "0"
        listed = json.loads((parent / files.RUN_MARK).read_text())["files"]["runs/0"]
        assert listed.startswith("run:") and files.is_run(listed)
        ours = _fill(slot, how, root)
        if reader == "foreign":
            assert (rundir.foreign(parent) is None) == ours, how
        elif reader == "owned":
            assert files.owned(parent, "runs/0/summary.json") == ours, how
        else:
            before = {p: p.read_bytes() for p in slot.rglob("*") if p.is_file() and not p.is_symlink()}
            files.remove_owned(parent)
            if ours:
                assert not parent.exists(), how
            else:  # whatever is at the slot is left as it was
                assert before and all(p.read_bytes() == b for p, b in before.items()), how


def test_an_older_bare_run_entry_vouches_for_nothing(tmp_path):
    parent = _parent(tmp_path)
    mark = json.loads((parent / files.RUN_MARK).read_text())
    mark["files"]["runs/0"] = files.RUN
    (parent / files.RUN_MARK).write_text(json.dumps(mark) + "\n")
    assert rundir.foreign(parent) == parent / "runs" / "0"
    assert not files.owned(parent, "runs/0/summary.json")
    files.remove_owned(parent)
    assert (parent / "runs" / "0" / "summary.json").is_file()
    assert os.path.isdir(parent)


@settings(max_examples=30, deadline=None)
@given(name=st.sampled_from((files.FILES_MARK, files.PARTIAL_MARK)), where=st.sampled_from(("top", "nested")),
       text=st.sampled_from(("my notes\n", '{"mjtrack": "files", "files": {}}\n', '{"mjtrack": "partial"}\n')))
def test_a_file_at_another_marks_name_in_a_run_is_not_mjtracks(name, where, text):
    # pass 21: --force deleted a user's .mjtrack-files and .mjtrack-partial in a run directory: the check skipped
    # every mark's name and the deletion unlinked them all. Only the run's own manifest is skipped, whatever the
    # other file's text says.
    with tempfile.TemporaryDirectory() as tmp:
        parent = _parent(Path(tmp))
        at = (parent if where == "top" else parent / "runs" / "0") / name
        at.write_text(text)
        assert rundir.foreign(parent) == at
        files.remove_owned(parent)
        assert at.read_text() == text


@pytest.mark.parametrize("how", HOWS)
def test_listed_run_is_the_entry_and_its_id(tmp_path, how):
    # what a campaign's worker may replace at runs/<i> under --keep-logs (pass 21: a resume replaced a user's run)
    parent = _parent(tmp_path)
    ours = _fill(parent / "runs" / "0", how, tmp_path)
    assert files.listed_run(parent, "runs/0") == ours
    assert not files.listed_run(parent, "runs/1")


@pytest.mark.physics
def test_a_resume_keeps_a_run_moved_in_at_a_lost_samples_name(tmp_path, capsys):
    from conftest import run_cli

    (tmp_path / "c.toml").write_text('name = "c"\nscenario = "hovercraft_unicycle"\nsamples = 2\nseed = 1\n[set]\n'
                                     'duration = 0.1\n[vary]\n"initial.yaw" = { uniform = [-1.0, 1.0] }\n')
    out = tmp_path / "A"
    assert run_cli(["campaign", str(tmp_path / "c.toml"), "--out", str(out), "--workers", "1", "--keep-logs",
                    "--quiet"], capsys)[0] == 0
    rows = (out / "runs.csv").read_text().splitlines(keepends=True)
    (out / "runs.csv").write_text("".join(rows[:-1]))  # as a kill between a sample's log and its row leaves it
    mine = fake_run(tmp_path / "mine", {"summary.json": '{"scenario": "mine"}\n'})
    shutil.rmtree(out / "runs" / "1")
    shutil.move(mine, out / "runs" / "1")
    code, _, err = run_cli(["campaign", str(tmp_path / "c.toml"), "--out", str(out), "--workers", "1", "--keep-logs",
                            "--resume", "--quiet"], capsys)
    assert code == 0, err
    assert (out / "runs" / "1" / "summary.json").read_text() == '{"scenario": "mine"}\n'
    assert "its log was not kept" in (out / "runs.csv").read_text()
