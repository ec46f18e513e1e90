"""mjtrack.vehicles.mjcf: a scene compiled once per process, copied for each use, compiled again when any
file it reads changes."""

import os
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjtrack.sim import runner
from mjtrack import vehicles
from mjtrack.vehicles import mjcf

from conftest import build


@pytest.fixture
def scene(tmp_path):
    """The shipped hovercraft scene and the model it includes, copied where the test may edit them."""
    for name in ("hovercraft_scene.xml", "hovercraft.xml"):
        shutil.copy(vehicles.models_dir() / name, tmp_path / name)
    return tmp_path / "hovercraft_scene.xml"


def test_each_load_gets_its_own_copy_of_one_compile(scene):
    first, second, third = (vehicles.load(str(scene)).mjmodel for _ in range(3))
    assert len({id(first), id(second), id(third)}) == 3
    for m in (first, second):  # a plant writes its timestep, integrator and limits into its model
        m.opt.timestep = 0.123
        m.body_mass[1] = 99.0
    fourth = vehicles.load(str(scene)).mjmodel
    assert third.opt.timestep == fourth.opt.timestep != 0.123
    assert third.body_mass[1] == fourth.body_mass[1] == 5.5


def test_an_edit_to_an_included_file_compiles_again(scene):
    assert vehicles.load(str(scene)).model.params["m"] == 5.5
    inner = scene.parent / "hovercraft.xml"
    stat = inner.stat()
    inner.write_text(inner.read_text().replace('mass="5.5"', 'mass="7.0"'))
    os.utime(inner, ns=(stat.st_atime_ns, stat.st_mtime_ns))  # the same time stamp: the key reads the bytes
    assert vehicles.load(str(scene)).model.params["m"] == 7.0


def _tetrahedron(scale: float) -> str:
    return "".join(f"v {x * scale} {y * scale} {z * scale}\n" for x, y, z in
                   ((0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1))) + "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"


def test_an_edit_to_a_mesh_it_names_compiles_again(scene):
    (scene.parent / "assets").mkdir()
    mesh = scene.parent / "assets" / "fin.obj"
    mesh.write_text(_tetrahedron(0.1))
    xml = scene.read_text().replace("<worldbody>", '<compiler meshdir="assets"/><asset><mesh name="fin" '
                                                   'file="fin.obj"/></asset><worldbody>', 1)
    scene.write_text(xml)
    before = vehicles.load(str(scene)).mjmodel.mesh_vert.max()
    mesh.write_text(_tetrahedron(0.25))
    # MuJoCo keeps meshes in an asset cache of its own, which misses an edit in the same second as the
    # last compile: a later time stamp, as any real edit has, gets past it.
    st = mesh.stat()
    os.utime(mesh, ns=(st.st_atime_ns, st.st_mtime_ns + 10**10))
    after = vehicles.load(str(scene)).mjmodel.mesh_vert.max()
    assert after > before


def test_a_scene_that_does_not_compile_is_never_kept(scene):
    good = scene.read_text()
    scene.write_text(good.replace("<worldbody>", "<worldbody><geom type='nonsense'/>", 1))
    for _ in range(2):
        with pytest.raises(Exception, match="nonsense"):
            vehicles.load(str(scene))
    scene.write_text(good)
    assert vehicles.load(str(scene)).model.params["m"] == 5.5


@pytest.mark.physics
def test_a_run_on_a_copy_is_bit_identical_to_one_on_a_fresh_compile():
    # 0.5 s of the paper's case, on a fresh compile and then on the cached copy: the same bits.
    mjcf.forget()
    runs = []
    for _ in range(2):
        setup = build("hovercraft_unicycle", "duration=0.5")
        runs.append(runner.run(setup, runner.make_plant(setup, "mujoco")))
    assert runs[0].steps == runs[1].steps > 0
    np.testing.assert_array_equal(runs[0].log, runs[1].log)


def test_an_xml_source_over_the_cap_is_not_read_and_not_cached(scene, monkeypatch):
    # A hostile include (a sparse 2 GB file) took seconds to read before MuJoCo refused it: past the cap the
    # key is not built, and MuJoCo compiles the scene uncached.
    assert mjcf.sources(scene) is not None
    monkeypatch.setattr(mjcf, "MAX_XML_BYTES", (scene.parent / "hovercraft.xml").stat().st_size - 1)
    assert mjcf.sources(scene) is None
    assert vehicles.load(str(scene)).model.params["m"] == 5.5


#: Where a file the scene reads can sit (the text added to the scene, or to the model it includes, and the
#: file's path beside the scene).
PLACES = {
    "mesh": ("scene", '<asset><mesh name="odd" file="odd.stl"/></asset>', "odd.stl"),
    "cube_face": ("scene", '<asset><texture name="odd" type="cube" fileright="odd.png"/></asset>', "odd.png"),
    "include": ("scene", '<include file="odd.xml"/>', "odd.xml"),
    "meshdir": ("scene", '<compiler meshdir="meshes"/><asset><mesh name="odd" file="odd.stl"/></asset>',
                "meshes/odd.stl"),
    "in_the_include": ("model", '<asset><mesh name="odd" file="odd.stl"/></asset>', "odd.stl"),
}
KINDS = {"fifo": (os.mkfifo, "a FIFO"), "directory": (os.mkdir, "a directory"),
         "device": (lambda p: os.symlink("/dev/zero", p), "a character device")}


@pytest.mark.parametrize("place, kind", [(p, "fifo") for p in PLACES] + [("mesh", "directory"), ("include", "device")])
def test_a_file_of_the_scene_that_is_not_a_regular_file_is_one_line_before_mujoco_opens_it(scene, place, kind):
    # The ninth pass: a FIFO mesh held MuJoCo's parser in open(), in C, past SIGTERM and SIGINT. Wherever the
    # file is named, whatever it is instead of a regular file, loading the scene is a ConfigError naming it.
    import subprocess
    import sys

    where, text, rel = PLACES[place]
    host = scene if where == "scene" else scene.parent / "hovercraft.xml"
    host.write_text(host.read_text().replace("</mujoco>", f"  {text}\n</mujoco>"))
    odd = scene.parent / rel
    odd.parent.mkdir(exist_ok=True)
    make, called = KINDS[kind]
    make(str(odd))
    probe = ("from mjtrack import vehicles\nfrom mjtrack.errors import ConfigError\n"
             f"try:\n    vehicles.load({str(scene)!r})\nexcept ConfigError as exc:\n    print(exc.key, exc.message)\n")
    try:
        out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=30)
    except subprocess.TimeoutExpired:
        pytest.fail(f"loading a scene with {called} as {rel} did not return in 30 s")
    assert out.returncode == 0, out.stderr
    # named as the scene names it, the path MuJoCo would open (a link's own name, not /dev/zero)
    assert out.stdout.startswith(f"vehicle {odd.absolute()} is {called}: "), out.stdout


def _body(name: str, mass: float) -> str:
    return f'<mujoco><worldbody><body name="{name}"><geom size="0.1" mass="{mass}"/></body></worldbody></mujoco>'


@settings(max_examples=30, deadline=None)
@given(depth=st.integers(1, 3), leaf=st.sampled_from(["top", "including", "both"]), sub_model=st.booleans(),
       decoy=st.booleans())
def test_mjcf_files_names_each_include_mujoco_loads(depth, leaf, sub_model, decoy):
    # The tenth pass: a nested include was looked up only at the top-level directory, where MuJoCo falls back to
    # the including file's own (xml.cc, IncludeXML), and a sub-model's includes were never read. Whatever the
    # tree, the list names the file MuJoCo compiled (told apart by a body's mass) and a FIFO there is one line.
    import tempfile
    from mjtrack.errors import ConfigError

    with tempfile.TemporaryDirectory() as tmp:
        top = Path(tmp)
        here, parent = top, top / "scene.xml"
        lines = ['<include file="d1/f.xml"/>']
        if sub_model:
            lines.append('<asset><model name="kid" file="sm/child.xml"/></asset>'
                         '<worldbody><body name="host"><attach model="kid" body="inner" prefix="k_"/></body></worldbody>')
        parent.write_text(f"<mujoco>{''.join(lines)}</mujoco>")
        for level in range(1, depth + 1):  # each file in a directory below the one including it
            here = here / f"d{level}"
            here.mkdir()
            nxt = f'<include file="d{level + 1}/f.xml"/>' if level < depth else '<include file="leaf.xml"/>'
            (here / "f.xml").write_text(f"<mujoco>{nxt}</mujoco>")
        if leaf in ("top", "both"):
            (top / "leaf.xml").write_text(_body("leaf", 1.0))
        if leaf in ("including", "both"):
            (here / "leaf.xml").write_text(_body("leaf", 2.0))
        read, unread = (top, here) if leaf != "including" else (here, top)
        expected = [(read / "leaf.xml").resolve()]
        if sub_model:  # a model of its own: its include resolves against its directory, never the scene's
            (top / "sm").mkdir()
            (top / "sm" / "child.xml").write_text('<mujoco><include file="inner.xml"/></mujoco>')
            (top / "sm" / "inner.xml").write_text(_body("inner", 3.0))
            if decoy:
                (top / "inner.xml").write_text(_body("inner", 4.0))
            expected.append((top / "sm" / "inner.xml").resolve())
        model = mujoco.MjModel.from_xml_path(str(top / "scene.xml"))
        assert model.body("leaf").mass[0] == (1.0 if read == top else 2.0)
        if sub_model:
            assert model.body("k_inner").mass[0] == 3.0
        listed = mjcf.mjcf_files(top / "scene.xml")
        assert all(e in listed for e in expected), (expected, listed)
        assert (unread / "leaf.xml").resolve() not in listed and (top / "inner.xml").resolve() not in listed
        assert mjcf.sources(top / "scene.xml")[0] == tuple((str(f), f.read_bytes()) for f in listed)
        for f in expected:  # the file MuJoCo would open, a FIFO: refused here, before MuJoCo opens it
            body = f.read_text()
            f.unlink()
            os.mkfifo(f)
            with pytest.raises(ConfigError) as refused:
                mjcf.mjcf_files(top / "scene.xml")
            assert refused.value.message.startswith(f"{f} is a FIFO: ") and "\n" not in refused.value.message
            f.unlink()
            f.write_text(body)
