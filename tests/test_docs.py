"""The README's three commands are the ones CI runs, every shipped scenario is valid, and the docs hold:
the site builds with strict link checks, every cited test exists, and the video hints run as written."""

import json
import os
import re
import shlex
import sys
from contextlib import ExitStack
from pathlib import Path

import pytest

from mjtrack.inputs import scenario
from mjtrack.studies.campaign import load as load_campaign

from conftest import ROOT, SCENARIOS, needs_gl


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


def test_ci_runs_the_readme_commands_in_a_virtual_environment():
    """CI takes the users' path: a venv made and activated, then the README's three commands, in order."""
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    steps = ["python -m venv .venv", ". .venv/bin/activate", *_readme_commands()[:3]]
    at = [ci.index(step) if step in ci else -1 for step in steps]
    assert -1 not in at and at == sorted(at), dict(zip(steps, at))
    readme = (ROOT / "README.md").read_text()
    assert "python -m venv .venv && . .venv/bin/activate" in readme.split("```bash")[0]


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_scenario_is_valid(path):
    raw = scenario.load(path)
    assert raw["name"] == path.stem
    assert raw.get("description")
    scenario.build(raw)


def _is_falsification(path) -> bool:
    return "[falsify]" in path.read_text()


def _is_margins(path) -> bool:
    return "[margins]" in path.read_text()


@pytest.mark.parametrize("path", sorted((ROOT / "campaigns").glob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_campaign_is_valid(path):
    if _is_falsification(path):
        from mjtrack.studies import falsify

        f = falsify.load(path)
        assert f.camp.name == path.stem and f.camp.description and f.trials >= 3 and f.budget >= f.population
        assert f"`{path.stem}`" in (ROOT / "docs" / "falsification-results.md").read_text()  # its measured result
        return
    if _is_margins(path):
        from mjtrack.studies import margins

        m = margins.load(path)
        assert m.camp.name == path.stem and m.camp.description and m.directions
        assert f"`{path.stem}`" in (ROOT / "docs" / "margins-results.md").read_text()  # its measured result
        return
    camp = load_campaign(path)
    assert camp.name == path.stem and camp.description and camp.total >= 8


def test_every_test_the_docs_cite_exists():
    # paper-notes and the READMEs name the test behind each claim; a renamed test must not leave a dangling name.
    defined = set()
    for f in (ROOT / "tests").glob("test_*.py"):
        defined |= set(re.findall(r"^def (test_\w+)", f.read_text(), re.M))
    files = {f.stem for f in (ROOT / "tests").glob("test_*.py")}
    docs = [ROOT / "README.md", ROOT / "models" / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    cited = set()
    for d in docs:
        cited |= set(re.findall(r"\b(test_\w+?)(?:\[[^\]]*\])?`", d.read_text()))
    missing = sorted(c for c in cited if c not in defined and c not in files)
    assert not missing, missing


#: What the docs' runnable steps are shortened by, as docs/index.md states: a run to 8 s (a clip at the
#: docs' fastest --speed 40 and 10 frames/s still holds two frames), a campaign to 2 samples and a
#: falsification to 4 trials of 2 simulations (the docs rerun trial 3's witness), each of 0.5 s, and
#: --workers to at most the 2 cores here (to 1 where a command leaves it to the cores: a worker's start
#: costs more than two short samples).
SHORTEN = {"run": ["--set", "duration=8"], "compare": ["--set", "duration=8"],
           "campaign": ["--samples", "2", "--set", "duration=0.5"],
           "falsify": ["--budget", "2", "--trials", "4", "--set", "duration=0.5"],
           "margins": ["--set", "duration=0.5"]}
#: Steps that another test runs already, by the test that does: not run twice.
RUN_ELSEWHERE = {"compile": "tests/test_cli.py::test_compile_runs_each_named_scenario_in_a_process_of_its_own",
                 "api.md python 1": "tests/test_api.py::test_the_docs_api_example_runs",
                 # a module of its own (numba caches by file): the page holds the file the tests run
                 "controllers.md python 1": "tests/test_docs.py::test_the_compiled_controller_example_is_the_file_the_tests_run"}
_STEP = re.compile(r"```(\w*)\n(.*?)```|`(mjtrack [^`\n]+)`", re.S)


def _page_steps(page: Path) -> list[tuple[str, str]]:
    """("mjtrack", argv string) and ("python", source) for every command and Python block on ``page``, in the
    page's order (a later step may use what an earlier one wrote)."""
    steps, blocks = [], 0
    for m in _STEP.finditer(page.read_text()):
        if m.group(3):
            steps.append(("mjtrack", m.group(3)))
        elif m.group(1) in ("", "bash", "sh", "console"):
            steps += [("mjtrack", line.split(" #")[0].strip()) for line in m.group(2).splitlines()
                      if line.strip().startswith("mjtrack ")]
        elif m.group(1) == "python":
            blocks += 1
            steps.append((f"python {blocks}", m.group(2)))
    return steps


def _runnable(command: str, scheduler: str | None) -> list[str] | None:
    """``command``'s argv as the test runs it (shortened, a real scheduler's address for the docs' one), or
    None for prose (`mjtrack run` alone, which does not parse) and synopses (NAME, FILE, [options], ...)."""
    from mjtrack.cli import _parser
    from mjtrack.errors import ConfigError

    argv = shlex.split(command)[1:]
    if "--scheduler" in argv:
        argv[argv.index("--scheduler") + 1] = scheduler
    if "--out" in argv and argv[argv.index("--out") + 1] == "DIR":
        argv[argv.index("--out") + 1] = "runs/dir"
    if any(re.search(r"[A-Z]{2,}", a) for a in argv) or "..." in argv or "[" in command:
        return None
    try:
        _parser().parse_args(argv)
    except (ConfigError, SystemExit):
        assert len(argv) == 1, f"{command} does not parse"  # a full command must (the test above says why)
        return None
    if "--workers" in argv:
        i = argv.index("--workers") + 1
        argv[i] = str(min(int(argv[i]), 2))
    elif argv[0] in ("campaign", "falsify", "margins") and "--scheduler" not in argv and "--sample" not in argv:
        argv += ["--workers", "1"]
    extra = [] if any(a.startswith("duration=") for a in argv) else list(SHORTEN.get(argv[0], []))
    if argv[0] == "margins" and "--budget" not in argv:
        extra += ["--budget", "2"] if _margins_vary(argv[1]) else []  # a level's worst-case search, cut to 2 runs
    if argv[0] == "campaign" and "--sample" in argv:
        extra = extra[2:]  # one sample replayed: --samples does not apply
    if argv[0] == "run" and any(a.endswith(".toml") and "witnesses" in a for a in argv):
        extra = []  # a witness reruns as it was found
    return argv + extra


def _margins_vary(name: str) -> bool:
    """Whether the margins file ``name`` (a shipped name, or my.toml: a copy of one) has a [vary] box."""
    from mjtrack.support.shipped import campaigns_dir, find

    path = find(name, campaigns_dir())
    return path.is_file() and "[vary]" in path.read_text()


PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _runs_something(page: Path) -> bool:
    """Whether a step of ``page`` runs here (pages of synopses alone, as outputs.md, have nothing to run)."""
    return any((_runnable(c, "tcp://127.0.0.1:1") or ["compile"])[0] not in RUN_ELSEWHERE if k == "mjtrack"
               else f"{page.name} {k}" not in RUN_ELSEWHERE for k, c in _page_steps(page))


@pytest.mark.physics
@needs_gl
@pytest.mark.parametrize("page", [p for p in PAGES if _runs_something(p)], ids=lambda p: p.name)
def test_every_command_and_python_block_the_docs_show_runs(page, tmp_path, monkeypatch, capsys):
    # The docs rot first in what they tell a user to type: the README's video hint once failed with
    # "--out: runs/h1 already exists", its GIF command wrote over the shipped docs/media file. Each page's
    # commands and Python blocks run here in the page's order, in a fresh directory holding scenarios/ (a
    # user's file, my.toml, is a copy of the page's first shipped campaign or falsification), shortened as
    # SHORTEN says; each must exit 0 and write its --out (and --video). A `--scheduler` runs on a real Dask
    # cluster started here. Named in RUN_ELSEWHERE: the steps another test runs.
    from mjtrack.cli import main
    from mjtrack.support.shipped import campaigns_dir

    from test_campaign import dask_cluster

    monkeypatch.chdir(tmp_path)
    (tmp_path / "scenarios").symlink_to(SCENARIOS)
    steps = _page_steps(page)
    named = [a for kind, c in steps if kind == "mjtrack" for a in shlex.split(c)
             if (campaigns_dir() / f"{a}.toml").is_file()]
    if named:
        (tmp_path / "my.toml").write_text((campaigns_dir() / f"{named[0]}.toml").read_text())
    ran, seen = 0, set()
    with ExitStack() as stack:
        scheduler = None
        for kind, text in steps:
            if kind != "mjtrack":
                if f"{page.name} {kind}" not in RUN_ELSEWHERE:
                    exec(compile(text, f"{page.name} {kind}", "exec"), {})
                    ran += 1
                continue
            if "--scheduler" in text and scheduler is None:
                scheduler = stack.enter_context(dask_cluster(workers=1))
            argv = _runnable(text, scheduler)
            if argv is None or argv[0] in RUN_ELSEWHERE or text in seen:  # a page may show a command twice
                continue
            seen.add(text)
            code = main([*argv, "--quiet"] if argv[0] in ("run", "campaign", "falsify", "margins", "compare", "render")
                        else argv)
            assert code == 0, (page.name, text, capsys.readouterr().err[-2000:])
            for flag in ("--out", "--video"):
                if flag in argv:
                    assert Path(argv[argv.index(flag) + 1]).exists(), (page.name, text, flag)
            ran += 1
    assert ran, f"{page.name}: nothing ran"


def test_the_docs_runnable_steps_are_found():
    # The runner above is parametrized by the pages with a step to run: a collector that found nothing
    # would leave it with no cases, a silent pass. These counts are today's, at the least.
    runnable = [c for p in PAGES for k, c in _page_steps(p) if k == "mjtrack" and _runnable(c, "tcp://127.0.0.1:1")]
    assert len(runnable) >= 30, runnable
    assert {"README.md", "api.md", "campaigns.md", "falsification.md", "results.md"} <= \
        {p.name for p in PAGES if _runs_something(p)}


def test_the_steps_run_elsewhere_name_real_tests():
    for where in RUN_ELSEWHERE.values():
        path, name = where.split("::")
        assert re.search(rf"^def {name}\(", (ROOT / path).read_text(), re.M), where


def test_the_readme_is_a_landing_page():
    # The README was a 716-line manual; the reference now lives in the docs site, the README links to it.
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 150
    for page in re.findall(r"\]\((docs/[^)#]+)", text):
        assert (ROOT / page).is_file(), page


def test_the_docs_site_builds_with_strict_link_checks(tmp_path):
    # mkdocs.yml sets strict and warns on a link to a missing page or file: either fails the build.
    import subprocess
    import sys

    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    out = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"), "-d",
                          str(tmp_path / "site")], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert (tmp_path / "site" / "index.html").is_file()
    for page in ("results", "campaign-results", "falsification-results", "outputs", "paper-notes"):
        assert (tmp_path / "site" / page / "index.html").is_file(), page


def _doc_commands() -> list[tuple[str, str]]:
    """(page, command) for every `mjtrack ...` the README and the docs show: the steps of ``_page_steps``, and a
    command in backticks anywhere, a code block's comment included."""
    out = []
    for page in PAGES:
        steps = [c for kind, c in _page_steps(page) if kind == "mjtrack"]
        out += [(page.name, c) for c in dict.fromkeys([*steps, *re.findall(r"`(mjtrack [^`\n]+)`", page.read_text())])]
    return out


def test_every_command_the_docs_show_parses_and_names_a_real_file():
    # Docs rot first in their commands: a renamed option, a required one left out, a scenario that
    # moved. Every full command (more than `mjtrack <command>` named in prose; no [optional] synopsis)
    # must parse with the CLI's own parser, and a shipped name or path it gives must exist.
    from mjtrack.cli import _parser
    from mjtrack.errors import ConfigError
    from mjtrack.support.shipped import campaigns_dir, find

    commands = [(p, c) for p, c in _doc_commands() if len(shlex.split(c)) > 2 and "[" not in c]
    assert len(commands) >= 25, commands
    bad = []
    for page, command in commands:
        argv = shlex.split(command)[1:]
        try:
            args = _parser().parse_args(argv)
        except (ConfigError, SystemExit) as exc:
            bad.append(f"{page}: {command} -> {exc}")
            continue
        target = getattr(args, "scenario", None) or getattr(args, "file", None)
        # NAME, FILE: placeholders; my.toml: the docs' example of a file the user writes
        if target and not re.search(r"[A-Z]{2,}", str(target)) and Path(target).name != "my.toml":
            shipped = find(target, campaigns_dir() if args.command in ("campaign", "falsify", "margins") else None)
            if not (shipped.is_file() or (ROOT / shipped).is_file() or str(target).startswith("runs/")):
                bad.append(f"{page}: {command} -> no such file {target}")
    assert not bad, "\n".join(bad)


def test_the_compiled_controller_example_is_the_file_the_tests_run():
    # docs/controllers.md shows tests/data/ctl_compiled.py as a user would write it; the test of the
    # compiled controller protocol runs that file, so the page and the test cannot drift apart.
    text = (ROOT / "docs" / "controllers.md").read_text()
    block = re.search(r"```python\n(\"\"\"A user's controller compiled with numba.*?)```", text, re.S).group(1)
    code = (ROOT / "tests" / "data" / "ctl_compiled.py").read_text()
    assert code.startswith(block) and "class Pursuit" in block and "def kernel" in block


def _results_table(page: Path = ROOT / "README.md") -> list[tuple[str, str, str]]:
    """(scenario, final error cell, Theorem 1 cell) of each row of the README's results table."""
    rows = re.findall(r"^\| `(\w+)` \| [^|]*\| ([^|]*)\| [^|]*\| ([^|]*)\|$", page.read_text(), re.M)
    return [(name, err.strip(), verdict.strip()) for name, err, verdict in rows]


def _shown(text: str) -> tuple[float, float]:
    """A number as the README shows it ("0.3431", "+1.2", "7.9e-6", "32,688") and half its last digit."""
    text = text.replace(",", "")
    mantissa = text.lower().split("e")[0]
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    exponent = int(text.lower().split("e")[1]) if "e" in text.lower() else 0
    return float(text), 0.5 * 10.0 ** (exponent - decimals)


def _quoted(final: str, verdict: str) -> list[tuple[str, str]]:
    """(summary.json field, the README's number) for each number of a row that the test checks: the final
    error (the first in its cell), Theorem 1's margins in %, its measured and required rates, the time of
    a first violation and epsilon; the rest of a cell (what a case is, its transient) is prose."""
    out = [("final_position_error_m", re.match(r"([\d.]+) m", final).group(1))]
    for check, key in (("decay", "decay"), ("error", "error_bound")):
        m = re.search(rf"\b{check}(?: broken)?(?: by the [\w ]+?)?\*{{0,2}}:? ([+-][\d.]+(?:e-?\d+)?)( %)?", verdict)
        if m:
            out.append((f"theorem1.{key}.margin_min" + (" %" if m.group(2) else ""), m.group(1)))
    m = re.search(r"\(([\d.]+) /s vs ([\d.]+)", verdict)
    if m:
        out += [("theorem1.decay.lambda_measured_per_s", m.group(1)), ("theorem1.lambda_per_s", m.group(2))]
    m = re.search(r"from ([\d.]+) s", verdict)
    if m:
        out.append(("theorem1.decay.t_first_violation_s", m.group(1)))
    m = re.search(r"epsilon = ([\d,.]+) m", verdict)
    if m:
        out.append(("theorem1.epsilon_m", m.group(1)))
    return out


def _verdict_word(verdict: str) -> dict:
    """The verdict a Theorem 1 cell opens with, as summary.json's theorem1 fields."""
    if verdict.startswith("holds"):
        return {"holds": True}
    if verdict.startswith("**decay broken"):
        return {"holds": False, "decay.holds": False}
    if verdict.startswith("**vacuous**") or verdict.startswith("vacuous"):
        return {"vacuous": True}
    raise AssertionError(f"a Theorem 1 cell this test cannot read: {verdict}")


def _field(summary: dict, path: str):
    value = summary
    for part in path.split("."):
        value = value[part]
    return value


def check_results_row(name: str, summary: dict) -> list[str]:
    """What in the README's row for ``name`` differs from ``summary`` (a run's summary.json) beyond the
    rounding shown; also used by the test that runs the row's case in continuous time."""
    (row,) = [r for r in _results_table() if r[0] == name]
    _, final, verdict = row
    bad = []
    for path, text in _quoted(final, verdict):
        scale = 100.0 if path.endswith(" %") else 1.0
        quoted, half = _shown(text)
        actual = _field(summary, path.removesuffix(" %")) * scale
        if not abs(actual - quoted) <= half * (1 + 1e-9):
            bad.append(f"{name}: {path} is {actual:.6g}, the README says {text}")
    for path, value in _verdict_word(verdict).items():
        if _field(summary["theorem1"], path) != value:
            bad.append(f"{name}: theorem1.{path} is {_field(summary['theorem1'], path)}, the README says {value}")
    return bad


def test_a_number_off_by_its_last_shown_digit_is_reported():
    # The check on a summary built from a row's own numbers: each as shown passes, each moved by 0.4 of its
    # last digit (within the rounding) passes, and each moved by a whole last digit is reported.
    name, final, verdict = _results_table()[0]
    quoted = _quoted(final, verdict)

    def summary(moved=None, by=0.0):
        out = {"theorem1": {"holds": True, "vacuous": False, "decay": {"holds": True}, "error_bound": {}}}
        for path, text in quoted:
            value, half = _shown(text)
            value += 2.0 * half * by if path == moved else 0.0
            *parents, leaf = path.removesuffix(" %").split(".")
            node = out
            for part in parents:
                node = node.setdefault(part, {})
            node[leaf] = value / (100.0 if path.endswith(" %") else 1.0)
        return out

    assert len(quoted) >= 5 and not check_results_row(name, summary())
    for path, _ in quoted:
        assert not check_results_row(name, summary(path, 0.4)), path
        assert len(check_results_row(name, summary(path, 1.0))) == 1, path
        assert len(check_results_row(name, summary(path, -1.0))) == 1, path


#: Rows whose run another test makes at full length, by that test (it calls check_results_row).
TABLE_ELSEWHERE = {
    "auv_helix_paper_literal": "tests/test_auv.py::test_papers_literal_gains_hold_in_continuous_time",
    "hovercraft_unicycle": "tests/test_regression.py::test_each_form_settles_on_its_predicted_relative_equilibrium",
    "hovercraft_unicycle_section3": "tests/test_regression.py::test_each_form_settles_on_its_predicted_relative_equilibrium",
    "hovercraft_unicycle_saturated": "tests/test_regression.py::test_saturated_fans_reach_the_same_equilibrium",
    "quadrotor_setpoint_inverted": "tests/test_quadrotor.py::test_upside_down_start_recovers_upright_and_keeps_the_error_bound",
    "quadrotor_helix_limits": "tests/test_quadrotor.py::test_real_rotors_track_the_helix_within_their_limits",
}


def test_the_results_table_is_read_whole():
    # A row the parser skipped would go unchecked: every shipped case in the table is read, with its final
    # error and its verdict, and the numbers it checks are at least today's.
    rows = _results_table()
    assert len(rows) >= 18 and all((SCENARIOS / f"{n}.toml").is_file() for n, _, _ in rows), rows
    assert sum(len(_quoted(f, v)) for _, f, v in rows) >= 70
    for _, f, v in rows:
        _verdict_word(v)
    assert _results_table(ROOT / "docs" / "results.md") == rows  # the results page repeats the table: the same
    for where in TABLE_ELSEWHERE.values():
        path, test = where.split("::")
        assert "check_results_row" in (ROOT / path).read_text().split(f"def {test}(")[1].split("\ndef ")[0], where


@pytest.mark.physics
@pytest.mark.parametrize("name", [n for n, _, _ in _results_table() if n not in TABLE_ELSEWHERE])
def test_the_readmes_results_table_is_what_its_command_gives(name, tmp_path, capsys):
    # The table's numbers were typed in by hand from summary.json; a change to the law, a model or a
    # scenario must fail here rather than leave the landing page wrong. Each row's command, as the text
    # above the table gives it (`mjtrack run scenarios/NAME.toml --out runs/NAME`, full length; figures
    # and report skipped, which do not change a number), against every number of the row the README
    # rounds (_quoted), to half its last digit.
    from conftest import run_cli

    code, _, err = run_cli(["run", str(SCENARIOS / f"{name}.toml"), "--out", str(tmp_path / name), "--no-figures",
                            "--no-report", "--quiet"], capsys)
    assert code == 0, err
    bad = check_results_row(name, json.loads((tmp_path / name / "summary.json").read_text()))
    assert not bad, "\n".join(bad)


def test_the_margins_tables_are_the_measured_records():
    # docs/margins-results.md's tables are docs/tools/margins_table.py's rendering of the margins.json files kept
    # in docs/tools/margins-measured/, one per shipped margins file: a number edited by hand, or a file shipped
    # and never measured, fails here.
    sys.path.insert(0, str(ROOT / "docs" / "tools"))
    import margins_table

    page = (ROOT / "docs" / "margins-results.md").read_text()
    assert margins_table.tables(margins_table.MEASURED) in page
    measured = sorted(p.stem for p in margins_table.MEASURED.glob("*.json"))
    assert measured == margins_table.shipped()
    for name in measured:
        rec = json.loads((margins_table.MEASURED / f"{name}.json").read_text())
        assert rec["margins"] == name and rec["held_means"].endswith("not a proof")
    import sampling_margins  # the sampled-data margins' table: the rows kept beside it, every scenario of the law

    rows = json.loads(sampling_margins.MEASURED.read_text())
    assert sampling_margins.table(rows) in page
    assert [r["scenario"] for r in rows] == [p.stem for p in sampling_margins.scenarios()]


def _score_module():
    import importlib.util

    spec = importlib.util.spec_from_file_location("score", ROOT / "benchmarks" / "falsification" / "score.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("which", ["suite", "heldout"])
def test_the_falsification_suites_tables_are_its_results(which):
    # docs/falsification-results.md's table of each problem set is score.py's rendering of its results.json and
    # its truths, and the goal's misses the page reports are the ones those results give for the default.
    from mjtrack.studies.falsify.optimizers import DEFAULT, OPTIMIZERS

    score = _score_module()
    score.SET = which
    results = score.load_results()
    shown = [o for o in OPTIMIZERS if any(k.endswith(f"/{o}") for k in results["scores"])]
    page = (ROOT / "docs" / "falsification-results.md").read_text()
    assert score.table(results, shown, DEFAULT) in page
    assert DEFAULT in shown and "random" in shown
    for p in score.problems():  # every problem has its truth and is scored by the default and by random
        assert score.truth(p) is not None, p
        for o in (DEFAULT, "random"):
            assert f"{p}/{o}" in results["scores"], (p, o)
    misses = score.goal(results, DEFAULT)
    assert misses == []  # the page says the default meets the goal on every problem
    assert "It meets\n  the goal on every problem" in page



def test_the_code_and_the_command_line_carry_no_timing_of_this_machine():
    # Timings go stale and differ by machine: docs/speed.md (and the pages it names) is the one place for
    # them. A number of seconds said to hold "here" or "on these cores" in a module or its help is refused.
    import re

    said = re.compile(r"\d[\d.]*(?:-\d[\d.]*)? ?(?:us|ms|s)\b[^\n]{0,24}\b(?:here|on (?:these|this|2) )")
    found = [f"{p.relative_to(ROOT)}:{i}" for p in sorted((ROOT / "mjtrack").rglob("*.py"))
             for i, line in enumerate(p.read_text().splitlines(), 1) if said.search(line)]
    assert not found, found
    assert said.search("a round trip costs 19-48 us here") and said.search("takes 58-65 s on 2 cores")
