"""The README's three commands are the ones CI runs, and every shipped scenario is valid."""

import re
import shlex

import pytest

from mjtrack import scenario

from conftest import ROOT, SCENARIOS


def _readme_commands():
    text = (ROOT / "README.md").read_text()
    block = re.search(r"```bash\n(.*?)```", text, re.S).group(1)
    return [line.split("#")[0].strip() for line in block.splitlines() if line.strip()]


def test_readme_opens_with_install_run_and_test():
    install, run, test = _readme_commands()[:3]
    assert install.startswith("pip install -e")
    assert run.startswith("mjtrack run ")
    assert test.startswith("python -m pytest")
    # The run command names a shipped scenario.
    assert (ROOT / shlex.split(run)[2]).is_file()


def test_ci_runs_the_readme_install_and_test_commands():
    install, _, test = _readme_commands()[:3]
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert install in ci
    assert test in ci


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_scenario_is_valid(path):
    raw = scenario.load(path)
    assert raw["name"] == path.stem
    assert raw.get("description")
    scenario.build(raw)
