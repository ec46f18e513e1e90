"""Headless rendering: tiny clips that decode, GIFs, render-from-log, and bad video options."""


import numpy as np
import pytest

from mjtrack.cli import main

from conftest import SCENARIOS, needs_gl


def _frames(path):
    import imageio.v3 as iio

    return iio.imread(path, index=None)


@needs_gl
def test_tiny_clip_decodes_with_the_requested_frames_and_size(tmp_path):
    out, video = tmp_path / "run", tmp_path / "clip.mp4"
    # 0.9 s at 10 fps and speed 1: frames at t = 0, 0.1, ..., 0.9.
    assert main(["run", str(SCENARIOS / "hovercraft_unicycle.toml"), "--out", str(out), "--set", "duration=0.9",
                 "--video", str(video), "--size", "64x48", "--fps", "10", "--no-figures", "--quiet"]) == 0
    frames = _frames(video)
    assert frames.shape == (10, 48, 64, 3)
    diffs = [np.abs(a.astype(int) - b.astype(int)).mean() for a, b in zip(frames[:-1], frames[1:])]
    assert min(diffs) > 0.1  # every frame differs from the last: the vehicle turns and moves
    assert not list(tmp_path.glob(".*partial*"))
    assert (out / "frames.npy").is_file()


@needs_gl
def test_gif_output(tmp_path):
    from PIL import Image

    video = tmp_path / "clip.gif"
    assert main(["run", "hovercraft_unicycle", "--out", str(tmp_path / "r"), "--set", "duration=2",
                 "--video", str(video), "--size", "64x48", "--fps", "2", "--speed", "1", "--no-figures"]) == 0
    with Image.open(video) as im:
        assert im.size == (64, 48) and im.n_frames == 5


@needs_gl
def test_render_replays_a_saved_run(tmp_path):
    out = tmp_path / "r"
    assert main(["run", "hovercraft_unicycle", "--out", str(out), "--set", "duration=3", "--no-figures"]) == 0
    video = tmp_path / "again.mp4"
    # From log.csv (no frames.npy): 3 s at speed 3 and 4 fps gives frames at t = 0, 0.75, ..., 3.
    assert main(["render", str(out), "--video", str(video), "--size", "64x48", "--fps", "4", "--speed", "3",
                 "--camera", "overview"]) == 0
    assert _frames(video).shape == (5, 48, 64, 3)


@needs_gl
def test_interrupted_render_leaves_no_file(tmp_path):
    from mjtrack import vehicles
    from mjtrack.outputs.video import VideoOptions, write_video

    veh = vehicles.load("hovercraft")
    frames = np.array([[0.1 * i, 0.0, 0.0, 0.1, 0.01 * i, 0.0, 0.0] for i in range(10)])
    opts = VideoOptions.from_args(tmp_path / "x.mp4", 10, "64x48")
    seen = []

    def stop(_):
        seen.append(1)
        if len(seen) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_video(veh.mjmodel, frames, 2, opts, "t", np.zeros((2, 2)), progress=stop)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("extra, key", [
    (["--size", "64x"], "--size"),
    (["--size", "63x48"], "--size"),
    (["--size", "0x0"], "--size"),
    (["--size", "-5x48"], "--size"),
    (["--size", "100000x100000"], "--size"),  # crashed the GL context
    (["--fps", "0"], "--fps"),
    (["--speed", "-2"], "--speed"),
    (["--camera", "drone"], "--camera"),
])
def test_bad_video_options_are_one_line_errors(tmp_path, capsys, extra, key):
    code = main(["run", "hovercraft_unicycle", "--out", str(tmp_path / "o"), "--video", str(tmp_path / "v.mp4"), *extra])
    err = capsys.readouterr().err
    assert code == 2 and key in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_missing_gl_is_a_one_line_error(tmp_path, monkeypatch, capsys):
    import mjtrack.outputs.video as video

    monkeypatch.setattr(video, "gl_unavailable", lambda: "no offscreen OpenGL context (test)")
    code = main(["run", "hovercraft_unicycle", "--out", str(tmp_path / "o"), "--video", str(tmp_path / "v.mp4")])
    err = capsys.readouterr().err
    assert code == 2 and "OpenGL" in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_unknown_video_format(tmp_path, capsys):
    code = main(["run", "hovercraft_unicycle", "--out", str(tmp_path / "o"), "--video", str(tmp_path / "v.avi")])
    assert code == 2 and ".mp4 or .gif" in capsys.readouterr().err


def test_a_narrow_frame_gets_the_compact_hud():
    # At 320x240 the HUD's first line, the scenario's name, covered a third of the frame's width.
    from mjtrack.outputs.video import HUD_FULL_WIDTH, hud_text

    full, compact = hud_text("hovercraft_unicycle", 12.5, 0.3431), hud_text("hovercraft_unicycle", 12.5, 0.3431, True)
    assert "hovercraft_unicycle" in full[0] and "hovercraft_unicycle" not in compact[0]
    assert compact[1].splitlines() == ["12.5 s", "0.343 m"] and 320 < HUD_FULL_WIDTH <= 640
    widest = max(len(s) for col in compact for s in col.splitlines())
    assert widest <= len("0.343 m")  # the widest line of either column: a few characters, not a name
