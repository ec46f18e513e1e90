"""A command in report.html replays only from what the run read (README, Replays; pass 19).

The page's one maker of commands, ``report._replay``, asks ``provenance.now`` for the value each label of
the record's ``inputs`` has now: a file outside the directory that the command reads (a vehicle's MJCF, a
controller's module, a campaign's scenario), mjtrack's sources, MuJoCo's and numpy's versions. Here the
inputs and their damage are generated: whatever is changed, and however, the command is left out with one
note naming it; rewritten with the same bytes, or left alone, it stays.
"""

import contextlib
import io
import os
import signal
import tempfile
from pathlib import Path

import mujoco
import numpy
import pytest
from hypothesis import given, settings, strategies as st

from mjtrack.inputs import provenance
from mjtrack.outputs import report
from mjtrack.support import _jit
from mjtrack.support.digest import sha

KINDS = provenance.FILE_LABELS
VERSIONS = provenance.VERSION_LABELS


def _damage(path: Path, how: str) -> bool:
    """Change ``path`` as ``how`` says; whether its content (what a replay reads) is now another."""
    if how == "same bytes":
        path.write_bytes(path.read_bytes())
        return False
    if how == "touched":
        os.utime(path, (1, 1))
        return False
    if how == "edited":
        path.write_bytes(path.read_bytes() + b"<!-- x -->")
    elif how == "truncated":
        path.write_bytes(b"")
    elif how == "deleted":
        path.unlink()
    elif how == "fifo":
        path.unlink()
        os.mkfifo(path)
    elif how == "directory":
        path.unlink()
        path.mkdir()
    elif how == "link to another":
        other = path.with_name(path.name + ".other")
        other.write_bytes(b"another file")
        path.unlink()
        path.symlink_to(other)
    elif how == "unreadable":
        if os.geteuid() == 0:  # root reads a 000 file: make it unreadable another way
            path.unlink()
            path.symlink_to(path)  # a loop of links: ELOOP
        else:
            path.chmod(0)
    return True


HOWS = ("same bytes", "touched", "edited", "truncated", "deleted", "fifo", "directory", "link to another",
        "unreadable")


def _page_dir(root: Path) -> Path:
    d = root / "out"
    d.mkdir()
    (d / "scenario.toml").write_text('name = "x"\n')  # unmarked: check_sources vouches for it, only inputs decide
    return d


@settings(max_examples=60, deadline=None)
@given(kinds=st.lists(st.sampled_from(KINDS), min_size=1, max_size=4), which=st.integers(0, 3),
       how=st.sampled_from(HOWS))
def test_a_command_is_left_out_exactly_when_an_input_it_reads_is_not_as_the_run_read_it(kinds, which, how):
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        d = _page_dir(root)
        paths = []
        for k, kind in enumerate(kinds):
            p = root / f"input{k}.{'py' if kind == 'controller module' else 'xml'}"
            p.write_bytes(f"<file {k}/>".encode())
            paths.append(p)
        reads = {**provenance.now(dict.fromkeys(VERSIONS, "")),
                 **{f"{kind} {p}": sha(p) for kind, p in zip(kinds, paths)}}
        assert provenance.changed(reads, provenance.now(reads)) == []
        target = which % len(paths)
        differs = _damage(paths[target], how)
        command, note = _stderr_of(lambda: _command(d, reads))
        if differs:
            assert command is None
            assert note.count("\n") == 1 and f"{kinds[target]} {paths[target]} is not as the run read it" in note
        else:
            assert command is not None and str(d / "scenario.toml") in command and note == ""


def _command(d: Path, reads):
    return report._replay("run", d, d, "scenario.toml", d.with_name("rerun"), None, reads=reads)


def _stderr_of(fn):
    buf = io.StringIO()
    with contextlib.redirect_stderr(buf):
        out = fn()
    return out, buf.getvalue()


@pytest.mark.parametrize("label, attribute", [("mjtrack sources", (_jit, "SOURCE_HASH")),
                                               ("mujoco", (mujoco, "__version__")),
                                               ("numpy", (numpy, "__version__"))])
def test_a_changed_version_or_source_leaves_the_command_out(tmp_path, monkeypatch, label, attribute):
    d = _page_dir(tmp_path)
    reads = provenance.now(dict.fromkeys(VERSIONS, ""))
    assert _stderr_of(lambda: _command(d, reads))[0] is not None
    monkeypatch.setattr(*attribute, "another")
    command, note = _stderr_of(lambda: _command(d, reads))
    assert command is None and f"{label} is not as the run read it" in note


@pytest.mark.parametrize("reads", [None, {"vehicle file /x": 3}, {4: "a"}, "a string", {}, {"mujoco": "4.2.0"}])
def test_a_record_that_does_not_say_what_it_read_gives_no_command(tmp_path, reads):
    d = _page_dir(tmp_path)
    record = {"provenance": {"inputs": reads}}
    command, note = _stderr_of(lambda: _command(d, report._reads(record)))
    assert command is None and "does not name the files a replay reads" in note


def test_an_unknown_label_never_compares_equal(tmp_path):
    assert provenance.now({"a label of no kind": "unknown"}) == {"a label of no kind": "unknown"}
    d = _page_dir(tmp_path)
    command, note = _stderr_of(lambda: _command(d, {"a label of no kind": "abc"}))
    assert command is None and "a label of no kind" in note


def test_a_searchs_own_settings_are_not_what_a_replay_reads():
    inputs = {"mjtrack sources": "a", "vehicle file /m.xml": "b", "falsify.optimizer": "random",
              "controller module /c.py": "c", "scenario file /s.toml": "d", "vehiclefile /x": "e"}
    assert provenance.replayed(inputs) == {k: v for k, v in inputs.items() if k not in ("falsify.optimizer",
                                                                                          "vehiclefile /x")}


def test_sha_never_blocks_on_a_fifo_and_names_what_is_not_a_file(tmp_path):
    f = tmp_path / "f"
    os.mkfifo(f)

    def hung(*_):
        raise TimeoutError("sha blocked on a FIFO")

    old = signal.signal(signal.SIGALRM, hung)
    signal.alarm(5)  # a blocking open fails the test in 5 s (PEP 475: the handler's exception ends the wait)
    try:
        assert sha(f) == "not a regular file"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    assert sha(tmp_path / "absent") == "not found"
    assert sha(tmp_path) == "not a regular file"
    (tmp_path / "g").write_bytes(b"abc")
    assert sha(tmp_path / "g", 64) == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"


def test_one_page_says_each_note_once(tmp_path, capsys):
    # ten samples of one campaign replay one campaign.toml: an edited scenario is one line, not ten
    d = _page_dir(tmp_path)
    reads = {f"scenario file {tmp_path / 'gone.toml'}": "0" * 16}
    token = report._SAID.set(set())
    try:
        for _ in range(3):
            assert _command(d, reads) is None
    finally:
        report._SAID.reset(token)
    assert capsys.readouterr().err.count("\n") == 1


@pytest.mark.parametrize("table", ["grid", "vary"])
def test_every_vehicle_a_campaign_can_run_is_in_its_inputs(tmp_path, table):
    # identity is the closure: a vehicle a [grid] or a [vary] choice names decides its rows as the base's does,
    # so resume and replay see an edit of its MJCF (only the base's files were hashed)
    import shutil

    from mjtrack.studies.campaign import spec
    from mjtrack.support.shipped import models_dir

    (tmp_path / "m").mkdir()
    for name in ("hovercraft.xml", "hovercraft_scene.xml"):
        shutil.copy(models_dir() / name, tmp_path / "m" / name)
    listed = '["m/hovercraft_scene.xml"]'
    (tmp_path / "c.toml").write_text('name = "c"\nscenario = "hovercraft_unicycle"\nsamples = 1\n'
                                     + (f'[grid]\nvehicle = {listed}\n' if table == "grid" else
                                        f'[vary]\nvehicle = {{ choice = {listed} }}\n'))
    camp = spec.load(tmp_path / "c.toml")
    for name in ("hovercraft.xml", "hovercraft_scene.xml"):
        f = (tmp_path / "m" / name).resolve()
        assert camp.inputs[f"vehicle file {f}"] == sha(f)
        assert f in camp.files
    assert any(label.startswith("vehicle file ") and str(models_dir()) in label for label in camp.inputs)  # the base's


@settings(max_examples=30, deadline=None)
@given(how=st.sampled_from(HOWS))
def test_a_command_names_its_copy_only_while_it_is_a_regular_file_there(how):
    # pass 20: a scenario.toml replaced by a link kept its command (the replay followed the link), and a deleted one
    # kept a command that named no file
    with tempfile.TemporaryDirectory() as tmp:
        d = _page_dir(Path(tmp))
        reads = provenance.now(dict.fromkeys(VERSIONS, ""))
        regular = how in ("same bytes", "touched", "edited", "truncated")
        _damage(d / "scenario.toml", how)
        command, note = _stderr_of(lambda: _command(d, reads))
        assert (command is not None) == regular, (how, note)
        assert (note == "") == regular and (regular or str(d / "scenario.toml") in note), note


def _includes(root: Path) -> Path:
    (root / "sub").mkdir()
    (root / "top.xml").write_text('<mujoco><include file="sub/inc.xml"/></mujoco>')
    (root / "sub" / "inc.xml").write_text('<mujoco><include file="opt.xml"/></mujoco>')
    (root / "sub" / "opt.xml").write_text("<mujoco/>")
    return root / "top.xml"


def _modules(root: Path) -> str:
    (root / "pass20ctl.py").write_text("import pass20helper\n\n\nclass Ctl:\n    pass\n")
    (root / "pass20helper.py").write_text("GAIN = 0.5\n")
    return "pass20ctl:Ctl"


# pass 20: a file put where MuJoCo or the import system looks first changed what a replay reads while every file
# the run read stayed as it was: an include beside the top model, a package beside the helper module it shadows
SHADOWS = {"an include beside the top model": ("vehicle includes", _includes, lambda r: (r / "opt.xml").write_text(
               "<mujoco><option timestep='0.1'/></mujoco>")),
           "a package that shadows a helper": ("controller closure", _modules, lambda r: (
               (r / "pass20helper").mkdir(), (r / "pass20helper" / "__init__.py").write_text("GAIN = 5.0\n"))),
           "a new module beside, imported by no one": ("controller closure", _modules, lambda r: (
               r / "unrelated.py").write_text("X = 1\n")),
           "a new file beside, included by no one": ("vehicle includes", _includes, lambda r: (
               r / "other.xml").write_text("<mujoco/>"))}


@pytest.mark.parametrize("case", sorted(SHADOWS))
def test_a_file_that_now_shadows_what_the_run_found_changes_its_inputs(case, tmp_path, monkeypatch):
    kind, make, plant = SHADOWS[case]
    monkeypatch.syspath_prepend(str(tmp_path))
    root = make(tmp_path)
    label = f"{kind} {root}"
    recorded = provenance.now({label: ""})
    assert recorded[label] not in ("unknown", "unreadable")
    plant(tmp_path)
    shadows = "by no one" not in case
    assert (provenance.changed(recorded, provenance.now(recorded)) == [label]) == shadows


@pytest.mark.parametrize("table", ["grid", "vary"])
def test_every_controller_target_a_campaign_can_run_is_in_its_inputs(tmp_path, monkeypatch, table):
    # pass 20: a gridded controller.target's module was in neither the identity nor the replay's inputs, so
    # --resume after an edit of it mixed rows of two modules
    from mjtrack.studies.campaign import spec
    from mjtrack.support.shipped import scenarios_dir

    monkeypatch.syspath_prepend(str(tmp_path))
    for m in ("a", "b"):
        (tmp_path / f"p20ctl_{m}.py").write_text("import numpy as np\nimport p20helper_" + m + "\n\n\nclass Ctl:\n"
                                                 "    def reset(self):\n        pass\n\n"
                                                 "    def compute(self, t, p, R, v, w, ref, model):\n"
                                                 "        return np.array([0.3, 0.0])\n")
        (tmp_path / f"p20helper_{m}.py").write_text("X = 1\n")
    text = (scenarios_dir() / "hovercraft_unicycle.toml").read_text()
    head, rest = text.split("[controller]", 1)
    (tmp_path / "s.toml").write_text(head.replace('vehicle = "hovercraft"', 'vehicle = "hovercraft"')
                                     + '[controller]\ntype = "python"\ntarget = "p20ctl_a:Ctl"\n\n'
                                     + rest[rest.index("[reference]"):])
    listed = '["p20ctl_a:Ctl", "p20ctl_b:Ctl"]'
    (tmp_path / "c.toml").write_text('name = "c"\nscenario = "s.toml"\nsamples = 1\n'
                                     + (f'[grid]\n"controller.target" = {listed}\n' if table == "grid" else
                                        f'[vary]\n"controller.target" = {{ choice = {listed} }}\n'))
    camp = spec.load(tmp_path / "c.toml")
    for name in ("p20ctl_b.py", "p20helper_b.py", "p20ctl_a.py"):
        f = (tmp_path / name).resolve()
        assert camp.inputs[f"controller module {f}"] == sha(f), sorted(camp.inputs)
    assert "controller closure p20ctl_b:Ctl" in camp.inputs


def test_a_runs_inputs_hash_where_its_files_were_found(tmp_path, monkeypatch):
    from mjtrack.inputs import scenario as scenario_mod
    from mjtrack.support.shipped import scenarios_dir

    monkeypatch.syspath_prepend(str(tmp_path))
    _modules(tmp_path)
    (tmp_path / "pass20ctl.py").write_text("import numpy as np\nimport pass20helper\n\n\nclass Ctl:\n"
                                           "    def reset(self):\n        pass\n\n"
                                           "    def compute(self, t, p, R, v, w, ref, model):\n"
                                           "        return np.array([0.3, 0.0])\n")
    text = (scenarios_dir() / "hovercraft_unicycle.toml").read_text()
    head, rest = text.split("[controller]", 1)
    (tmp_path / "s.toml").write_text(head + '[controller]\ntype = "python"\ntarget = "pass20ctl:Ctl"\n\n'
                                     + rest[rest.index("[reference]"):])
    setup = scenario_mod.build(scenario_mod.load(tmp_path / "s.toml"))
    got = provenance.inputs(setup)
    assert got[f"vehicle includes {Path(setup.vehicle.path).absolute()}"] == provenance.now(got)[
        f"vehicle includes {Path(setup.vehicle.path).absolute()}"]
    assert got["controller closure pass20ctl:Ctl"] == provenance.now(got)["controller closure pass20ctl:Ctl"]
    assert provenance.changed(got, provenance.now(got)) == []
    assert {k.split(" ", 2)[0] + " " + k.split(" ", 2)[1] for k in got if " " in k} >= {
        "vehicle includes", "vehicle file", "controller closure", "controller module"}


def test_a_module_imported_by_a_computed_name_is_found_again_by_its_name(tmp_path, monkeypatch):
    # pass 21: a helper the build imported by a computed name (no static closure sees it) was hashed by content
    # alone, so a package put beside it, which the replay imports instead, kept the command
    monkeypatch.syspath_prepend(str(tmp_path))
    f = tmp_path / "p21helper.py"
    f.write_text("G = 1.0\n")
    label = f"controller module {f}"
    recorded = provenance.now({label: ""})
    assert recorded[label] == sha(f)
    (tmp_path / "p21helper").mkdir()
    (tmp_path / "p21helper" / "__init__.py").write_text("G = 5.0\n")
    assert provenance.now(recorded)[label] == f"shadowed by {tmp_path / 'p21helper' / '__init__.py'}"
    outside = tmp_path.parent / f"{tmp_path.name}-elsewhere.py"  # under no sys.path entry: its content decides
    outside.write_text("X = 1\n")
    assert provenance.now({f"controller module {outside}": ""})[f"controller module {outside}"] == sha(outside)


def test_mjcf_files_are_the_ones_mujoco_opens_through_a_link(tmp_path):
    # pass 21: through a link in another directory, MuJoCo looks for the scene's includes beside the link, and
    # mjtrack hashed the ones beside its target
    import mujoco

    from mjtrack.vehicles.mjcf import mjcf_files

    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "scene.xml").write_text('<mujoco><worldbody><body name="hull"><freejoint/>'
                                              '<include file="inertia.xml"/></body></worldbody></mujoco>')
    for where, mass in (("a", 2.0), ("b", 7.0)):
        (tmp_path / where / "inertia.xml").write_text(f'<mujoco><inertial pos="0 0 0" mass="{mass}" '
                                                      'diaginertia="1 1 1"/></mujoco>')
    link = tmp_path / "a" / "link.xml"
    link.symlink_to(tmp_path / "b" / "scene.xml")
    opened = mujoco.MjModel.from_xml_path(str(link)).body("hull").mass[0]
    listed = mjcf_files(link)
    assert opened == 2.0  # MuJoCo's own answer: the link's directory
    assert listed == [link, tmp_path / "a" / "inertia.xml"]


def test_one_page_reads_each_records_inputs_once(tmp_path, monkeypatch):
    # a campaign's worst samples all replay one campaign.toml: its inputs are hashed once a page, not once a command
    d = _page_dir(tmp_path)
    reads = provenance.now(dict.fromkeys(VERSIONS, ""))
    calls = []
    real = provenance.now
    monkeypatch.setattr(provenance, "now", lambda r: calls.append(1) or real(r))
    token = report._NOW.set({})
    try:
        assert all(_command(d, reads) is not None for _ in range(3))
    finally:
        report._NOW.reset(token)
    assert len(calls) == 1
    _command(d, reads)  # outside a page: read each time, never a stale answer kept across pages
    assert len(calls) == 2
