"""A wheel works outside the checkout: the shipped models, scenarios and campaigns are package data.

The wheel is built from this checkout and installed, without its dependencies, into a fresh virtual
environment that sees this interpreter's site directories, a venv's or the system's (so nothing is downloaded but
the build backend);
then the three commands a new user types run from a directory far from the checkout.
"""

import os
import subprocess
import sys
import zipfile

import pytest

from conftest import ROOT


@pytest.mark.physics
def test_a_wheel_installed_elsewhere_finds_its_shipped_files(tmp_path):
    dist = tmp_path / "dist"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(ROOT)],
                           capture_output=True, text=True)
    assert build.returncode == 0, build.stderr[-2000:]
    (wheel,) = dist.glob("mjtrack-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    for f in ("mjtrack/_shipped/models/hovercraft_scene.xml", "mjtrack/_shipped/scenarios/hovercraft_unicycle.toml",
              "mjtrack/_shipped/campaigns/hover_global.toml", "mjtrack/outputs/templates/report.html.j2"):
        assert f in names, f
    assert not [n for n in names if n.startswith(("tests/", "models/", "scenarios/", "campaigns/"))]

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    # The dependencies come from this interpreter's own site directories, by a .pth line each: under a venv,
    # --system-site-packages would give the base interpreter's packages, not the venv's, where mujoco is.
    # A .pth line only adds a path, so the .pth hooks there (this checkout's editable mjtrack) do not run.
    (site,) = (venv / "lib").glob("python3*/site-packages")
    (site / "outer.pth").write_text("".join(f"{p}\n" for p in sys.path if p.endswith(("site-packages", "dist-packages"))))
    # --ignore-installed: the venv sees this interpreter's editable mjtrack, of the same version, which pip
    # would otherwise take as the wheel already installed
    inst = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps",
                           "--ignore-installed", str(wheel)], capture_output=True, text=True)
    assert inst.returncode == 0, inst.stderr[-2000:]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    # MJTRACK_NO_JIT: the installed copy's sources live elsewhere, so numba would compile every law anew
    # (minutes); what is checked here is that the files are found, which the interpreter shows as well.
    env = {k: v for k, v in os.environ.items() if not k.startswith(("MJTRACK_", "PYTHONPATH"))}
    env.update(MJTRACK_NO_JIT="1", MUJOCO_GL="disabled")

    def mjtrack(*argv):
        return subprocess.run([str(venv / "bin" / "mjtrack"), *argv], cwd=elsewhere, env=env, capture_output=True,
                              text=True, timeout=600)

    where = subprocess.run([str(py), "-c", "import mjtrack, mjtrack.support.shipped as s; print(mjtrack.__file__); "
                                           "print(s.models_dir())"], cwd=elsewhere, env=env, capture_output=True,
                           text=True)
    package, models = where.stdout.split()
    assert package.startswith(str(venv)) and models.startswith(str(venv)), where.stdout
    listing = mjtrack("list")
    assert listing.returncode == 0 and "hovercraft_unicycle" in listing.stdout and "hover_global" in listing.stdout, \
        listing
    ran = mjtrack("run", "hovercraft_unicycle", "--out", "h1", "--set", "duration=0.05", "--quiet")
    assert ran.returncode == 0 and (elsewhere / "h1" / "summary.json").is_file(), ran.stderr
    replay = mjtrack("campaign", "hover_global", "--sample", "0", "--out", "z0", "--set", "duration=0.05", "--quiet")
    assert replay.returncode == 0 and (elsewhere / "z0" / "report.html").is_file(), replay.stderr
    assert "mjtrack 0.1.0" in mjtrack("--version").stdout
