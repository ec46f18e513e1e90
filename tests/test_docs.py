"""The README's three commands are the ones CI runs, every shipped scenario is valid, and the docs hold:
the site builds with strict link checks, every cited test exists, and the video hints run as written."""

import os
import re
import shlex
from pathlib import Path

import pytest

from mjtrack import scenario
from mjtrack.campaign import load as load_campaign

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


def _is_falsification(path) -> bool:
    return "[falsify]" in path.read_text()


@pytest.mark.parametrize("path", sorted((ROOT / "campaigns").glob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_campaign_is_valid(path):
    if _is_falsification(path):
        from mjtrack import falsify

        f = falsify.load(path)
        assert f.camp.name == path.stem and f.camp.description and f.trials >= 3 and f.budget >= f.population
        assert f"`{path.stem}`" in (ROOT / "docs" / "falsification-results.md").read_text()  # its measured result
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


def _readme_video_hints() -> list[str]:
    """Every `mjtrack ...` command in backticks in the README and the docs that writes a video."""
    text = "\n".join(p.read_text() for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))])
    return [c for c in re.findall(r"`(mjtrack [^`]+)`", text) if "--video" in c and "FILE" not in c]


@pytest.mark.physics
@needs_gl
def test_the_readmes_video_hints_work_as_written(tmp_path, monkeypatch, capsys):
    # The README said "add --video runs/h1/run.mp4 to the first command", which --out then refused
    # (runs/h1 exists), and its GIF command wrote over the shipped docs/media file, which was refused too.
    from mjtrack.cli import main

    hints = _readme_video_hints()
    assert any(h.startswith("mjtrack render runs/h1 ") for h in hints) and len(hints) >= 3, hints
    monkeypatch.chdir(tmp_path)
    (tmp_path / "scenarios").symlink_to(SCENARIOS)
    first = shlex.split(_readme_commands()[1])[1:]
    # Shortened: each clip then holds a few frames (the shortest hint plays 40 x faster at 10 frames/s).
    assert main([*first, "--set", "duration=8", "--quiet"]) == 0
    for hint in hints:
        argv = shlex.split(hint)[1:]
        if argv[0] == "run":
            argv += ["--set", "duration=8"]
        assert main([*argv, "--quiet"]) == 0, (hint, capsys.readouterr().err)
        video = argv[argv.index("--video") + 1]
        assert (tmp_path / video).stat().st_size > 0, hint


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
    """(page, command) for every `mjtrack ...` the README and the docs show, in backticks or shell blocks."""
    out = []
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = page.read_text()
        out += [(page.name, m) for m in re.findall(r"`(mjtrack [^`\n]+)`", text)]
        for block in re.findall(r"```(?:bash|sh|console)?\n(.*?)```", text, re.S):
            out += [(page.name, line.split(" #")[0].strip()) for line in block.splitlines()
                    if line.strip().startswith("mjtrack ")]
    return out


def test_every_command_the_docs_show_parses_and_names_a_real_file():
    # Docs rot first in their commands: a renamed option, a required one left out, a scenario that
    # moved. Every full command (more than `mjtrack <command>` named in prose; no [optional] synopsis)
    # must parse with the CLI's own parser, and a shipped name or path it gives must exist.
    from mjtrack.cli import _parser
    from mjtrack.errors import ConfigError
    from mjtrack.shipped import campaigns_dir, find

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
            shipped = find(target, campaigns_dir() if args.command in ("campaign", "falsify") else None)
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
