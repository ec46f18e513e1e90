"""The mutant lists of docs/tools stay applicable: each mutant's text stands once in its file, the file
it makes still parses, and the tests it names exist. A refactor that moves or rewrites a guarded line otherwise leaves its mutant
unapplied, and the guard unheld, until someone runs the tool (which then stops at the first)."""

import importlib
import sys

import pytest

from conftest import ROOT

LISTS = ("hostile_mutants", "tally_mutants", "margins_mutants", "figure_mutants", "onestep_mutants")


def _mutants():
    sys.path.insert(0, str(ROOT / "docs" / "tools"))
    try:
        for name in LISTS:
            for i, mutant in enumerate(importlib.import_module(name).MUTANTS):
                yield pytest.param(mutant, id=f"{name}[{i}]")
        survivors = importlib.import_module("survivors")  # a measurement's survivors, re-run by survivors.py
        for name in survivors.SURVIVORS:
            for i, mutant in enumerate(survivors.mutants(name)):
                yield pytest.param(mutant, id=f"survivors-{name}[{i}]")
    finally:
        sys.path.remove(str(ROOT / "docs" / "tools"))


@pytest.mark.parametrize("mutant", list(_mutants()))
@pytest.mark.filterwarnings("ignore::SyntaxWarning")  # a mutant may be `x is (3, 13)`: Python warns as it compiles
def test_a_mutant_applies_where_it_says_and_names_tests_that_exist(mutant):
    rel, old, new, tests = mutant
    path = ROOT / rel
    assert path.is_file(), rel
    assert path.read_text().count(old) == 1, f"{rel}: the mutant's text stands {path.read_text().count(old)} times"
    assert old != new
    if rel.endswith(".py"):  # a mutant that does not parse kills nothing: its tests cannot even import it
        compile(path.read_text().replace(old, new, 1), rel, "exec")
    assert (ROOT / tests[0]).is_file(), tests
