"""Every command report.html prints replays what it names, from any directory (README, Replays).

Each kind of output is made as a user would, from one directory and with relative paths (``--out o``, a
campaign's vehicle relative to its file, runs on a plant other than MuJoCo's); then every command its page
shows is run as printed from another directory, and the replay must be the run it names: the same plant,
and the same numbers where the run is deterministic.
"""

import csv
import html
import json
import re
import shlex
import shutil
from pathlib import Path

import numpy as np
import pytest

from mjtrack.outputs import report
from mjtrack.support.shipped import models_dir

from conftest import run_cli

pytestmark = pytest.mark.physics

CAMPAIGN = """name = "{name}"
scenario = "hovercraft_unicycle"
seed = 1
{samples}{plant}[set]
duration = 0.2
vehicle = "models/hovercraft_scene.xml"
{extra}"""
VARY = """[vary]
"controller.ke" = { uniform = [0.3, 0.5] }
"""
# The twelfth pass: a vehicle drawn by [vary] as a path relative to the campaign file (was read against the cwd,
# and kept relative in the output's campaign.toml).
VARIED_VEHICLE = """name = "cv"
scenario = "hovercraft_unicycle"
seed = 1
samples = 2
[set]
duration = 0.2
[vary]
vehicle = { choice = ["models/hovercraft_scene.xml"] }
"controller.ke" = { uniform = [0.3, 0.5] }
"""
# Every trial falsified at once (an error never below 1 mm): each trial has a witness to replay.
FALSIFY = """[requirements]
tight = "always (err <= 0.001)"
[falsify]
objective = "tight"
budget = 2
trials = 1
population = 2
optimizer = "random"
[vary]
"controller.ke" = { uniform = [0.3, 0.5] }
"""
MARGINS = """[margins]
objective = "theorem1.error_bound"
tolerance = 0.2
directions = { "controller.model.damping_scale" = { from = 1.0, to = 0.05 } }
"""


USER_CONTROLLER = """import numpy as np


class Constant:
    def reset(self):
        pass

    def compute(self, t, p, R, v, w, ref, model):
        return np.array([0.1, 0.0])
"""


def _commands(page: Path) -> list[str]:
    """Every command the page shows, unquoted from its HTML."""
    return [html.unescape(c) for c in re.findall(r'<code class="cmd">([^<]*)</code>', page.read_text())]


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """Output directories of each kind, made with relative paths from ``made/here``."""
    root = tmp_path_factory.mktemp("made")
    here = root / "here"
    (here / "models").mkdir(parents=True)
    for name in ("hovercraft.xml", "hovercraft_scene.xml"):
        shutil.copy(models_dir() / name, here / "models" / name)
    (here / "c.toml").write_text(CAMPAIGN.format(name="c", samples="samples = 2\n", plant="", extra=VARY)
                                 .replace('scenario = "hovercraft_unicycle"', 'scenario = "s.toml"'))
    (here / "cv.toml").write_text(VARIED_VEHICLE)
    # a user's own scenario, vehicle and controller, beside the outputs: the files a replay reads outside them
    shipped = (Path(report.__file__).parents[2] / "scenarios" / "hovercraft_unicycle.toml").read_text()
    (here / "s.toml").write_text(shipped.replace('vehicle = "hovercraft"', 'vehicle = "models/hovercraft_scene.xml"'))
    (here / "myctl.py").write_text(USER_CONTROLLER)
    head, rest = (here / "s.toml").read_text().split("[controller]", 1)
    (here / "sp.toml").write_text(head + '[controller]\ntype = "python"\ntarget = "myctl:Constant"\n\n'
                                  + rest[rest.index("[reference]"):])
    (here / "f.toml").write_text(CAMPAIGN.format(name="f", samples="", plant='plant = "ode"\n', extra=FALSIFY))
    (here / "m.toml").write_text(CAMPAIGN.format(name="m", samples="", plant='plant = "ode"\n', extra=MARGINS))
    argvs = {
        "run-continuous": ["run", "hovercraft_unicycle", "--plant", "continuous", "--set", "duration=0.2"],
        "run-ode": ["run", "hovercraft_unicycle", "--plant", "ode", "--set", "duration=0.2"],
        "run-mujoco": ["run", "hovercraft_unicycle", "--set", "duration=0.2"],
        "run-here": ["run", "s.toml", "--set", "duration=0.2"],
        "run-python": ["run", "sp.toml", "--set", "duration=0.2"],
        "comparison": ["compare", "s.toml", "--controllers", "aguiar-hespanha,lookahead", "--plant", "ode",
                            "--set", "duration=0.2"],
        "campaign": ["campaign", "c.toml", "--workers", "1"],
        "campaign-vary": ["campaign", "cv.toml", "--workers", "1"],
        "falsify": ["falsify", "f.toml", "--workers", "1"],
        "margins": ["margins", "m.toml", "--workers", "1"],
    }
    from mjtrack.cli import main

    mp = pytest.MonkeyPatch()
    mp.chdir(here)  # every path the commands name is relative to here, as a user types them
    mp.syspath_prepend(str(here))  # where the user's controller module is found
    try:
        for kind, argv in argvs.items():
            extra = ["--no-figures"] if kind.startswith(("run", "comparison")) else []
            assert main([*argv, "--out", kind, "--quiet", *extra]) == 0, kind
    finally:
        mp.undo()
    elsewhere = root / "elsewhere"
    elsewhere.mkdir()
    return here, elsewhere


def _replayed(command: str, elsewhere: Path, monkeypatch, capsys) -> Path:
    """Run ``command`` as printed, from ``elsewhere``; the directory it wrote."""
    argv = shlex.split(command)
    assert argv[0] == "mjtrack"
    monkeypatch.chdir(elsewhere)
    code, _, err = run_cli([*argv[1:], "--quiet"], capsys)
    assert code == 0, (command, err)
    out = Path(argv[argv.index("--out") + 1])
    assert out.is_absolute(), command  # the page names no directory relative to where it was made
    return out


def _log(d: Path) -> np.ndarray:
    return np.loadtxt(d / "log.csv", delimiter=",", skiprows=1)


@pytest.mark.parametrize("kind", ["run-continuous", "run-ode", "run-mujoco"])
def test_a_runs_rerun_command_replays_it_on_its_plant_from_elsewhere(made, kind, monkeypatch, capsys):
    here, elsewhere = made
    (command,) = _commands(here / kind / report.NAME)
    out = _replayed(command, elsewhere, monkeypatch, capsys)
    a, b = (json.loads((d / "summary.json").read_text()) for d in (here / kind, out))
    assert b["plant"] == a["plant"] == kind.split("-")[1]
    assert np.array_equal(_log(here / kind), _log(out), equal_nan=True)  # the same trajectory, number for number


def test_each_run_of_a_comparison_replays_on_the_comparisons_plant(made, monkeypatch, capsys):
    here, elsewhere = made
    commands = _commands(here / "comparison" / report.NAME)
    assert len(commands) == 2
    for command in commands:
        out = _replayed(command, elsewhere, monkeypatch, capsys)
        name = out.name.removeprefix("comparison-")
        original = here / "comparison" / name
        assert json.loads((out / "summary.json").read_text())["plant"] == "ode"
        assert np.array_equal(_log(original), _log(out), equal_nan=True)


@pytest.mark.parametrize("kind", ["campaign", "campaign-vary"])
def test_a_campaigns_sample_replays_with_its_relative_vehicle_from_elsewhere(made, kind, monkeypatch, capsys):
    here, elsewhere = made
    with open(here / kind / "runs.csv", newline="") as f:
        rows = {r["sample"]: r for r in csv.DictReader(f)}
    assert {r["status"] for r in rows.values()} == {"ok"}
    commands = _commands(here / kind / report.NAME)
    assert len(commands) == 2
    for command in commands:
        out = _replayed(command, elsewhere, monkeypatch, capsys)
        summary = json.loads((out / "summary.json").read_text())
        sample = shlex.split(command)[shlex.split(command).index("--sample") + 1]
        assert summary["final_position_error_m"] == pytest.approx(float(rows[sample]["final_position_error_m"]),
                                                                  rel=1e-9)
        assert summary["plant"] == "mujoco"


def test_a_campaign_whose_vary_draws_a_relative_vehicle_runs_from_elsewhere(made, monkeypatch, capsys):
    # The twelfth pass: the drawn path was read against the cwd: from elsewhere every row was invalid.
    here, elsewhere = made
    monkeypatch.chdir(elsewhere)
    code, _, err = run_cli(["campaign", str(here / "cv.toml"), "--workers", "1", "--out", "cv-elsewhere", "--quiet"],
                           capsys)
    assert code == 0, err
    with open(elsewhere / "cv-elsewhere" / "runs.csv", newline="") as f:
        assert {r["status"] for r in csv.DictReader(f)} == {"ok"}


@pytest.mark.parametrize("kind", ["falsify", "margins"])
def test_a_searchs_witnesses_replay_on_its_plant_from_elsewhere(made, kind, monkeypatch, capsys):
    here, elsewhere = made
    commands = _commands(here / kind / report.NAME)
    assert commands, f"the {kind} page shows no command to replay"
    for command in commands:
        out = _replayed(command, elsewhere, monkeypatch, capsys)
        assert json.loads((out / "summary.json").read_text())["plant"] == "ode", command


@pytest.mark.parametrize("kind", ["run-mujoco", "comparison", "campaign", "falsify", "margins"])
def test_a_page_remade_by_report_gives_every_command_the_first_gave(made, kind, tmp_path, capsys):
    # pass 18: a command replays only a file its manifest vouches for; a comparison's runs are vouched for by their
    # own manifests, nested in the comparison's, and must keep their commands
    here, _ = made
    d = tmp_path / kind
    shutil.copytree(here / kind, d, symlinks=True)
    first = [c.replace(str(here / kind), str(d)) for c in _commands(d / report.NAME)]
    assert first
    code, _, err = run_cli(["report", str(d)], capsys)
    assert code == 0 and "left out" not in err, err
    assert _commands(d / report.NAME) == first


# Pass 19: a campaign's --sample command was kept after the scenario file its campaign.toml names was edited,
# and replayed another run. Each kind's page, remade after one file it reads outside its directory changed, has
# no command for it and one note; remade after a file it does not read changed (a run's own scenario, which it
# copied), it keeps every command.
EDITS = [("run-here", "models/hovercraft.xml", True), ("run-here", "s.toml", False),
         ("run-python", "myctl.py", True), ("run-python", "sp.toml", False),
         ("comparison", "models/hovercraft_scene.xml", True), ("comparison", "s.toml", False),
         ("campaign", "s.toml", True), ("campaign", "c.toml", False), ("campaign", "models/hovercraft.xml", True), ("campaign-vary", "models/hovercraft_scene.xml", True),
         ("falsify", "models/hovercraft.xml", True), ("falsify", "f.toml", False),
         ("margins", "models/hovercraft_scene.xml", True)]


@pytest.mark.parametrize("kind, edited, read", EDITS, ids=[f"{k}-{e}" for k, e, _ in EDITS])
def test_a_page_remade_after_an_input_changed_gives_no_command_that_reads_it(made, kind, edited, read, tmp_path,
                                                                             capsys, monkeypatch):
    here, _ = made
    monkeypatch.syspath_prepend(str(here))  # the user's environment, where the run found its controller's module
    d = tmp_path / kind
    shutil.copytree(here / kind, d, symlinks=True)
    first = _commands(d / report.NAME)
    assert first
    f = here / edited
    before = f.read_bytes()
    try:
        f.write_bytes(before + b"\n<!-- an edit -->\n" if f.suffix == ".xml" else before + b"\n# an edit\n")
        code, _, err = run_cli(["report", str(d)], capsys)
    finally:
        f.write_bytes(before)  # the module's other tests read it as it was
    assert code == 0, err
    if read:
        assert _commands(d / report.NAME) == []
        notes = err.splitlines()  # one for each file the page would replay (a comparison's runs, a margin's pair)
        assert notes and all(f"{f.resolve()} is not as the run read it" in n for n in notes), err
    else:
        assert len(_commands(d / report.NAME)) == len(first) and "left out" not in err, err
