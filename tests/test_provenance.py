"""Every result says what made it: mjtrack's version and commit, the libraries, the machine, the command,
the start time, and the SHA-256 of every input file (mjtrack.inputs.provenance)."""

import hashlib
import json
import subprocess
from pathlib import Path

import mujoco
import numpy
import pytest

import mjtrack
from mjtrack.inputs import provenance

from conftest import ROOT, SCENARIOS, run_cli

SHORT = ["--set", "duration=0.05", "--no-figures", "--quiet"]
MJCF = [ROOT / "models" / f for f in ("hovercraft_scene.xml", "hovercraft.xml")]


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _check(block: dict, command: list[str], inputs: list[Path]) -> None:
    assert block["mjtrack"] == mjtrack.__version__
    assert block["libraries"]["mujoco"] == mujoco.__version__ and block["libraries"]["numpy"] == numpy.__version__
    assert set(block["libraries"]) == {"mujoco", "numpy", "scipy", "numba"} and all(block["libraries"].values())
    assert block["python"] and block["platform"] and block["cpu"] and block["started"].endswith("+00:00")
    assert block["command"] == ["mjtrack", *command]
    files = block["input_files_sha256"]
    for f in inputs:  # each input, by its resolved path, with its content's hash
        assert files[str(f.resolve())] == _sha(f), f
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True)
    if head.returncode == 0:
        assert block["git"]["commit"] == head.stdout.strip() and isinstance(block["git"]["dirty"], bool)


def test_a_runs_summary_names_its_inputs_versions_and_command(tmp_path, capsys):
    argv = ["run", "hovercraft_unicycle", "--out", str(tmp_path / "o"), *SHORT]
    assert run_cli(argv, capsys)[0] == 0
    block = json.loads((tmp_path / "o" / "summary.json").read_text())["provenance"]
    _check(block, argv, [SCENARIOS / "hovercraft_unicycle.toml", *MJCF])


@pytest.mark.physics
def test_a_campaign_a_comparison_and_a_falsification_name_theirs(tmp_path, capsys):
    camp = tmp_path / "c.toml"
    camp.write_text('name = "p"\nscenario = "hovercraft_unicycle"\nsamples = 1\nseed = 1\n[set]\nduration = 0.05\n'
                    '[vary]\n"initial.yaw" = { uniform = [-1.0, 1.0] }\n')
    argv = ["campaign", str(camp), "--out", str(tmp_path / "c"), "--quiet"]
    assert run_cli(argv, capsys)[0] == 0
    _check(json.loads((tmp_path / "c" / "campaign.json").read_text())["provenance"], argv,
           [camp, SCENARIOS / "hovercraft_unicycle.toml", *MJCF])

    argv = ["compare", "hovercraft_unicycle", "--controllers", "aguiar-hespanha,lookahead", "--out",
            str(tmp_path / "k"), *SHORT]
    assert run_cli(argv, capsys)[0] == 0
    _check(json.loads((tmp_path / "k" / "comparison.json").read_text())["provenance"], argv,
           [SCENARIOS / "hovercraft_unicycle.toml", *MJCF])

    fals = tmp_path / "f.toml"
    fals.write_text(camp.read_text().replace('name = "p"', 'name = "q"').replace("samples = 1\n", "") +
                    '[requirements]\nnear = "always (err <= 4.5)"\n'
                    '[falsify]\nobjective = "near"\nbudget = 2\ntrials = 1\npopulation = 2\noptimizer = "random"\n')
    argv = ["falsify", str(fals), "--out", str(tmp_path / "f"), "--quiet"]
    code, _, err = run_cli(argv, capsys)
    assert code == 0, err
    _check(json.loads((tmp_path / "f" / "falsify.json").read_text())["provenance"], argv,
           [fals, SCENARIOS / "hovercraft_unicycle.toml", *MJCF])


def test_an_edited_input_file_changes_its_hash(tmp_path):
    f = tmp_path / "model.xml"
    f.write_text("<mujoco/>")
    before = provenance.record([f])["input_files_sha256"][str(f)]
    assert before == hashlib.sha256(b"<mujoco/>").hexdigest()
    f.write_text("<mujoco model='x'/>")
    after = provenance.record([f])["input_files_sha256"][str(f)]
    assert after == _sha(f) and before != after
    assert provenance.record([tmp_path / "gone.xml"])["input_files_sha256"][str(tmp_path / "gone.xml")] == "not found"
