"""report.html: one self-contained page per output directory, checked as HTML and in a real browser.

The browser is Debian's Chromium driven by Playwright (.ci/run installs both); where it is missing the
browser tests skip, except under MJTRACK_REQUIRE_BROWSER=1 (CI), where that is a failure.
"""

import json
import os
import shutil
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from mjtrack.outputs import files, report, rundir

from conftest import run_cli

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
try:
    import playwright.sync_api  # noqa: F401
    _NO_BROWSER = None if CHROMIUM else "no chromium on PATH (apt-get install chromium)"
except ImportError:
    _NO_BROWSER = "playwright is not installed (pip install -e '.[dev]')"
if _NO_BROWSER and os.environ.get("MJTRACK_REQUIRE_BROWSER") == "1":
    raise RuntimeError(f"MJTRACK_REQUIRE_BROWSER=1 but {_NO_BROWSER}")
needs_browser = pytest.mark.skipif(_NO_BROWSER is not None, reason=_NO_BROWSER or "")

CAMPAIGN = """name = "rep"
description = "two short samples"
scenario = "hovercraft_unicycle"
{samples}seed = 2
[set]
duration = 0.5
[vary]
"initial.yaw" = {{ uniform = [-1.0, 1.0] }}
{extra}"""
FALSIFY = """[requirements]
near = "always (err <= 4.5)"
[falsify]
objective = "near"
budget = 2
trials = 1
population = 2
optimizer = "random"
"""
MARGINS = """[margins]
objective = "theorem1.error_bound"
tolerance = 0.2
rays = 1
[margins.directions]
"controller.model.damping_scale" = { from = 1.0, to = 0.5 }
"controller.rate" = { from = 1000.0, to = 500.0 }
"""


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    """One directory of each kind, made by the command line as a user would."""
    d = tmp_path_factory.mktemp("reports")
    from mjtrack.cli import main

    (d / "c.toml").write_text(CAMPAIGN.format(samples="samples = 2\n", extra=""))
    (d / "f.toml").write_text(CAMPAIGN.format(samples="", extra=FALSIFY).replace('"rep"', '"repf"'))
    (d / "m.toml").write_text(CAMPAIGN.format(samples="", extra=MARGINS).replace('"rep"', '"repm"').replace(
        '[vary]\n"initial.yaw" = { uniform = [-1.0, 1.0] }\n', ""))
    runs = {
        "run": ["run", "hovercraft_unicycle", "--out", str(d / "run"), "--set", "duration=2", "--quiet"],
        "campaign": ["campaign", str(d / "c.toml"), "--out", str(d / "campaign"), "--quiet", "--workers", "1"],
        "comparison": ["compare", "hovercraft_unicycle", "--controllers", "aguiar-hespanha,lookahead", "--out",
                       str(d / "comparison"), "--set", "duration=0.5", "--quiet"],
        "falsify": ["falsify", str(d / "f.toml"), "--out", str(d / "falsify"), "--quiet", "--workers", "1"],
        "margins": ["margins", str(d / "m.toml"), "--out", str(d / "margins"), "--quiet", "--workers", "1"],
    }
    for kind, argv in runs.items():
        assert main(argv) == 0, kind
    return d


KINDS = ["run", "campaign", "comparison", "falsify", "margins"]


class _Page(HTMLParser):
    """What a check needs of the page: the data-key cells, the resource URLs, and the text."""

    def __init__(self):
        super().__init__()
        self.values, self.urls, self.text = {}, [], []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "data-key" in a:
            self.values[a["data-key"]] = json.loads(a["data-value"])
        for k in ("src", "href"):
            if k in a:
                self.urls.append(a[k])

    def handle_data(self, data):
        self.text.append(data)


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text())
    return page


def _at(record, key):
    for part in key.split("."):
        record = record[int(part)] if isinstance(record, list) else record[part]
    return record


@pytest.mark.physics
@pytest.mark.parametrize("kind", KINDS)
def test_each_kind_has_a_report_whose_numbers_are_its_jsons(outputs, kind):
    d = outputs / kind
    path = d / report.NAME
    assert path.is_file() and "report.html" in json.loads((d / rundir.RUN_MARK).read_text())["files"]
    assert rundir.foreign(d) is None  # listed in the mark: --force may replace the directory
    page = _parse(path)
    record = json.loads((d / report.RECORDS[kind]).read_text())
    assert len(page.values) >= 4, page.values
    for key, value in page.values.items():
        assert value == _at(record, key), key  # exact: data-value is the JSON's own number
    # self-contained: every image is embedded, every link stays inside the directory
    assert page.urls and all(u.startswith("data:image/png;base64,") or not (":" in u or u.startswith("/"))
                             for u in page.urls), page.urls
    assert "provenance" in path.read_text() and record["provenance"]["started"] in path.read_text()


@pytest.mark.physics
def test_a_campaigns_report_shows_its_checks_and_replays_its_worst_sample(outputs, capsys):
    text = (outputs / "campaign" / report.NAME).read_text()
    page = _parse(outputs / "campaign" / report.NAME)
    assert {f"theorem1.checks.{c}.violation_upper_95" for c in ("holds", "error_bound", "decay")} <= set(page.values)
    assert "initial.yaw" in text and "uniform" in text
    cmd = next(line for line in text.splitlines() if "--sample" in line)
    argv = cmd.split('<code class="cmd">')[1].split("</code>")[0].split()[1:]
    code, _, err = run_cli(argv, capsys)  # the replay command, as printed, runs
    assert code == 0, err


def test_report_rewrites_a_page_and_refuses_what_is_not_an_output(tmp_path, capsys):
    plain = tmp_path / "plain"
    plain.mkdir()
    code, _, err = run_cli(["report", str(plain)], capsys)
    assert code == 2 and "no mjtrack mark" in err and len(err.strip().splitlines()) == 1
    assert list(plain.iterdir()) == []


@pytest.mark.physics
def test_the_report_command_rewrites_a_page_mjtrack_then_owns(outputs, capsys):
    d = outputs / "run"
    (d / report.NAME).unlink()
    code, out, _ = run_cli(["report", str(d)], capsys)
    assert code == 0 and out.strip() == str(d / report.NAME) and rundir.foreign(d) is None


def _blank(png: bytes) -> bool:
    import imageio.v3 as iio

    img = iio.imread(png)
    return float(np.asarray(img, float).std()) < 5.0


@pytest.mark.physics
@needs_browser
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("width", [1100, 390])  # a laptop and a phone
def test_the_browser_renders_each_report_offline_with_its_jsons_numbers(outputs, kind, width, tmp_path):
    from playwright.sync_api import sync_playwright

    path = outputs / kind / report.NAME
    record = json.loads((outputs / kind / report.RECORDS[kind]).read_text())
    problems, requests = [], []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=[
            "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--no-first-run"])
        try:
            page = browser.new_page(viewport={"width": width, "height": 800})
            page.on("console", lambda m: problems.append(m.text) if m.type in ("error", "warning") else None)
            page.on("pageerror", lambda e: problems.append(str(e)))
            page.on("request", lambda r: requests.append(r.url))
            page.goto(path.as_uri())
            cells = page.eval_on_selector_all("[data-key]", "els => els.map(e => [e.dataset.key, e.dataset.value, "
                                                             "e.innerText])")
            shot = page.screenshot(full_page=True)
            overflow = page.evaluate("document.documentElement.scrollWidth - window.innerWidth")
        finally:
            browser.close()
    assert problems == [], problems
    assert requests == [path.as_uri()], requests  # the page itself, and nothing else: no network, no CDN
    assert len(cells) >= 4
    for key, value, shown in cells:
        assert json.loads(value) == _at(record, key), key
        assert shown.strip() and shown.strip() != "undefined", key
    assert not _blank(shot)
    assert overflow <= 1, f"the page is {overflow} px wider than a {width} px screen"


@pytest.mark.physics
def test_plot_refreshes_the_figures_a_report_embeds(outputs, capsys):
    # plot redrew figures/ but left report.html showing the old ones.
    import base64

    for kind in ("run", "campaign"):
        d = outputs / kind
        figure = sorted((d / "figures").glob("*.png"))[0]
        embedded = base64.b64encode(figure.read_bytes()).decode()
        page = (d / report.NAME).read_text()
        assert embedded in page
        files.write(d, report.NAME, page.replace(embedded, "STALE"))  # as if drawn before the figures changed
        code, out, _ = run_cli(["plot", str(d)], capsys)
        assert code == 0 and str(d / report.NAME) in out
        page = (d / report.NAME).read_text()
        assert "STALE" not in page and base64.b64encode(figure.read_bytes()).decode() in page, kind
        assert rundir.foreign(d) is None


@pytest.mark.physics
@pytest.mark.parametrize("command", ["report", "plot"])
def test_a_report_html_mjtrack_did_not_write_is_never_replaced(outputs, tmp_path, capsys, command):
    # report and plot rewrote DIR/report.html whatever it was: a user's own page of that name went.
    d = tmp_path / "run"
    shutil.copytree(outputs / "run", d)
    (d / report.NAME).unlink()
    mark = json.loads((d / rundir.RUN_MARK).read_text())
    del mark["files"][report.NAME]
    (d / rundir.RUN_MARK).write_text(json.dumps(mark))
    (d / report.NAME).write_text("my own notes")
    code, _, err = run_cli([command, str(d)], capsys)
    assert code == 2 and "mjtrack did not write it" in err and len(err.strip().splitlines()) == 1, err
    assert (d / report.NAME).read_text() == "my own notes"


@pytest.mark.parametrize("name", ["..", ".", "", "a/../..", "/etc"])
def test_href_of_a_name_that_is_not_one_component_is_no_link(name):
    # a controller named ".." would link the page above its directory: no link at all
    assert report._href(name, report.NAME) is None
    assert report._href("lookahead", report.NAME) == "./lookahead/report.html"
