"""The thirteenth hostile pass's findings, each closed where its class passes: what mjtrack prints (one stream),
the text it accepts (one door), the addresses it connects to (one check), and the API's relative paths."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from conftest import ROOT
from mjtrack.errors import ConfigError
from mjtrack.support.text import one_line, shown, utf8

ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
# every code point, lone surrogates and C0/C1 controls included
ANY_TEXT = st.text(st.characters(min_codepoint=0, max_codepoint=0x10FFFF, blacklist_categories=()), max_size=40)


def _mjtrack(args: list, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mjtrack", *args], capture_output=True, cwd=cwd, env=ENV,
                          timeout=900)


def _terminal_safe(text: str) -> bool:
    return all(c.isprintable() or c == "\n" for c in text)


# --- what mjtrack prints passes one stream, which escapes what a terminal would act on ---------------------


@given(ANY_TEXT)
def test_shown_text_holds_only_characters_a_terminal_prints(text):
    out = shown(text)
    assert _terminal_safe(out) and out.count("\n") == text.count("\n")
    out.encode("utf-8")  # raises on a lone surrogate: a UTF-8 terminal can print what is shown
    assert shown(out) == out  # shown twice is shown once: nothing is escaped again
    assert "\n" not in one_line(text) and _terminal_safe(one_line(text))


@given(ANY_TEXT)
def test_the_clis_streams_escape_what_they_write_and_the_progress_bar_keeps_its_returns(text):
    from mjtrack.cli import _Guarded

    sink = io.StringIO()
    _Guarded(sink).write(text)
    assert sink.getvalue() == shown(text)
    raw = io.StringIO()
    _Guarded(raw).raw.write(text)
    assert raw.getvalue() == text


@pytest.mark.physics
def test_a_name_with_terminal_controls_cannot_rewrite_the_result_line(tmp_path):
    # pass 13: the name's ESC [2K, CR and ESC [8m printed raw: a diverged run read "hovercraft_unicycle: ok"
    text = (ROOT / "scenarios" / "hovercraft_unicycle.toml").read_text().splitlines()
    text[0] = 'name = "h\\u001b[2K\\rhovercraft_unicycle: ok - all fine\\u001b[8m"'
    (tmp_path / "s.toml").write_text("\n".join(text) + "\n")
    got = _mjtrack(["run", "s.toml", "--set", "duration=0.2", "--set", "limits.max_position_error=0.5", "--out", "o",
                    "--quiet"], tmp_path)
    assert got.returncode == 1
    for stream in (got.stdout, got.stderr):
        assert b"\x1b" not in stream and b"\r" not in stream, stream
    assert got.stdout.decode().startswith("h\\x1b[2K\\rhovercraft_unicycle: ok - all fine\\x1b[8m: diverged")


def test_a_figures_text_with_controls_is_drawn_as_its_escape():
    # a control character has no glyph: matplotlib warned "Glyph 27 missing" for each, and drew boxes
    import warnings

    from mjtrack.outputs.figures import Figure

    fig = Figure()
    ax = fig.add_subplot()
    title = ax.set_title("h\x1b[2K\rname")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig.savefig(io.BytesIO(), format="png")
    assert title.get_text() == "h\\x1b[2K\\rname"


# --- the text mjtrack accepts: what UTF-8 encodes, at the one door of a caller's values and of argv ----------


@given(st.text(min_size=1, max_size=8), st.integers(0xD800, 0xDFFF), st.text(max_size=8))
def test_a_lone_surrogate_is_refused_at_the_door_by_its_key(before, surrogate, after):
    import mjtrack

    bad = before + chr(surrogate) + after
    with pytest.raises(ConfigError, match="^description: expected UTF-8 text"):
        mjtrack.load_scenario("hovercraft_unicycle", set={"description": bad})
    with pytest.raises(ConfigError, match="^notes: expected UTF-8 text"):  # a key, not a value
        mjtrack.Scenario({"name": "n", "notes": {bad: 1}})


@given(st.text(max_size=30).filter(lambda s: all(not 0xD800 <= ord(c) <= 0xDFFF for c in s)))
def test_text_utf8_encodes_passes_the_door_unchanged(text):
    assert utf8("key", text) is text


@pytest.mark.parametrize("args", [
    ["run", b"h\xff.toml", "--out", "o"],  # pass 13: it ran, then report.html's write raised UnicodeEncodeError
    ["run", "hovercraft_unicycle", "--set", "duration=0.2", "--out", b"o\xe9"],
    ["run", "hovercraft_unicycle", "--set", b"description=x\xff", "--out", "o"],
])
def test_an_argument_that_is_not_utf8_is_one_line_before_anything_runs(tmp_path, args):
    (tmp_path / "h\udcff.toml").write_bytes((ROOT / "scenarios" / "hovercraft_unicycle.toml").read_bytes())
    argv = [os.fsdecode(a) if isinstance(a, bytes) else a for a in args]
    got = _mjtrack(argv, tmp_path)
    err = got.stderr.decode()
    assert got.returncode == 2 and "expected UTF-8 text" in err and len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err and not any(p.name.startswith("o") for p in tmp_path.iterdir())


@given(ANY_TEXT, st.integers(0xD800, 0xDFFF))
@settings(max_examples=25, deadline=None)
def test_the_one_writer_writes_any_text_as_utf8(tmp_path_factory, text, surrogate):
    # a controller's message is untrusted text the doors never see: written as its escape, never a lost run
    from mjtrack.outputs import files

    text = text[:len(text) // 2] + chr(surrogate) + text[len(text) // 2:]
    root = tmp_path_factory.mktemp("w")
    files.write(root, "t.txt", text)
    data = (root / "t.txt").read_bytes()
    assert data.decode("utf-8") == text.encode("utf-8", "backslashreplace").decode("utf-8")


def test_a_save_into_a_directory_not_utf8_is_refused_by_name(tmp_path):
    from mjtrack.api import RunResult

    with pytest.raises(ConfigError, match="^directory: expected UTF-8 text"):
        RunResult.save(object.__new__(RunResult), str(tmp_path / "o\udce9"))


# --- the API's relative vehicle path is the caller's working directory's, as --set takes it ---------------


@pytest.mark.physics
def test_a_saved_api_run_with_a_relative_vehicle_reruns_from_its_own_scenario_file(tmp_path, monkeypatch):
    # pass 13: scenario.toml kept "m/hovercraft.xml", which its reader resolves against s/: the rerun failed
    import mjtrack

    (tmp_path / "m").mkdir()
    for f in (ROOT / "models").glob("hovercraft*.xml"):
        (tmp_path / "m" / f.name).write_bytes(f.read_bytes())
    monkeypatch.chdir(tmp_path)
    r = mjtrack.run("hovercraft_unicycle", set={"duration": 0.2, "vehicle": "m/hovercraft.xml"})
    r.save("s")
    assert f'vehicle = "{tmp_path / "m" / "hovercraft.xml"}"' in (tmp_path / "s" / "scenario.toml").read_text()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    got = _mjtrack(["run", str(tmp_path / "s" / "scenario.toml"), "--out", "o", "--quiet", "--no-report"], elsewhere)
    assert got.returncode == 0, got.stderr


# --- the scheduler's address: Dask's TCP comm, checked before anything is written --------------------------


@given(scheme=st.sampled_from(["ucx", "tls", "ws", "wss", "inproc", "udp", "TCP", "tcp:"]),
       host=st.from_regex(r"[a-z0-9.]{1,12}", fullmatch=True), port=st.integers(0, 99999))
def test_a_scheduler_address_of_another_comm_is_refused_by_name(scheme, host, port):
    from mjtrack.studies.campaign.execute import scheduler_address

    with pytest.raises(ConfigError, match="^--scheduler: expected tcp://HOST:PORT or HOST:PORT"):
        scheduler_address(f"{scheme}://{host}:{port}")


@given(host=st.from_regex(r"[a-z0-9][a-z0-9.-]{0,20}", fullmatch=True) | st.just("[::1]"),
       port=st.integers(1, 65535), tcp=st.booleans())
def test_a_tcp_scheduler_address_is_taken(host, port, tcp):
    from mjtrack.studies.campaign.execute import scheduler_address

    address = f"{'tcp://' if tcp else ''}{host}:{port}"
    assert scheduler_address(address) == address


def test_a_ucx_scheduler_is_one_line_and_writes_nothing(tmp_path):
    # pass 13: distributed's TypeError was a traceback, rc 1
    (tmp_path / "c.toml").write_text('name = "tiny"\nscenario = "hovercraft_unicycle"\nsamples = 2\nseed = 1\n'
                                     '[set]\nduration = 0.5\n[vary]\n"controller.ke" = { uniform = [0.3, 0.5] }\n')
    got = _mjtrack(["campaign", "c.toml", "--out", "out", "--scheduler", "ucx://127.0.0.1:1", "--quiet"], tmp_path)
    err = got.stderr.decode()
    assert got.returncode == 2 and err.startswith("mjtrack: error: --scheduler: expected tcp://HOST:PORT"), err
    assert len(err.splitlines()) == 1, err
    assert not (tmp_path / "out").exists()


# --- smaller ---------------------------------------------------------------------------------------------


def test_a_progress_that_is_not_callable_is_refused_before_the_run():
    import mjtrack

    with pytest.raises(ConfigError, match="^progress: expected None or a callable"):
        mjtrack.run("hovercraft_unicycle", set={"duration": 0.1}, progress=1)


def test_the_continuous_plant_names_the_controller_it_cannot_close():
    import mjtrack

    raw = mjtrack.load_scenario("hovercraft_unicycle").raw
    raw["controller"] = {"type": "lookahead"}
    with pytest.raises(ConfigError, match="controller.type = 'lookahead'"):
        mjtrack.run(mjtrack.Scenario(raw, set={"duration": 0.1}), plant="continuous")
