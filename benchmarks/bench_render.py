"""Offscreen rendering and encoding speed, at 640x480 by default.

    python benchmarks/bench_render.py --json

render_fps:      frames drawn per second (scene, reference curve, trail, HUD), no encoding
render_only_fps: a bare frame of the same scene: update, render and read back, nothing drawn on it
encode_fps:      pre-drawn frames encoded to H.264 per second
end_to_end_fps:  the full `write_video` pipeline on a logged run (ffmpeg encodes in its own
                 process while the next frame is drawn)
ratio:           end_to_end_fps / render_fps (1.0: encoding is entirely hidden behind drawing)
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mjtrack.sim import runner
from mjtrack.inputs import scenario  # noqa: E402  (mjtrack first: it picks MUJOCO_GL)
import mujoco  # noqa: E402

from mjtrack.outputs.video import FrameRenderer, VideoOptions, _Writer, hud_text, write_video  # noqa: E402

CASES = {"hovercraft_unicycle": ROOT / "scenarios" / "hovercraft_unicycle.toml",
         "auv_helix": ROOT / "scenarios" / "auv_helix.toml"}


def bench(name: str, path: Path, frames: int, size: str) -> dict:
    fps, speed = 30.0, 10.0
    duration = frames * speed / fps
    setup = scenario.build(scenario.load(path, [f"duration={duration}"]))
    opts = VideoOptions.from_args("x.mp4", fps, size, "track", speed)
    result = runner.run(setup, runner.make_plant(setup, "mujoco"), frame_every=opts.frame_every(setup.timestep))
    rows = result.frames[:frames]
    dim = setup.vehicle.model.dim
    curve = np.array([setup.reference.position(t) for t in np.linspace(0, duration, 800)])

    fr = FrameRenderer(setup.vehicle.mjmodel, opts.width, opts.height, opts.camera)
    curve3 = fr.lift(curve)
    trail = np.array([fr.body_position(r[dim + 2:]) for r in rows])
    drawn = []
    t0 = time.perf_counter()
    for i, r in enumerate(rows):
        drawn.append(fr.render_gl(r[dim + 2:], r[1:1 + dim], curve3, trail[: i + 1], hud_text(name, r[0], r[1 + dim])))
    render_fps = len(rows) / (time.perf_counter() - t0)

    buf = np.empty_like(drawn[0])
    t0 = time.perf_counter()
    for r in rows:  # what the scene alone costs: no curve, trail or HUD
        fr.data.qpos[:] = r[dim + 2:]
        mujoco.mj_forward(fr.model, fr.data)
        mujoco.mjv_updateScene(fr.model, fr.data, fr._opt, fr._pert, fr._cam, mujoco.mjtCatBit.mjCAT_ALL, fr.scene)
        mujoco.mjr_render(fr._rect, fr.scene, fr._con)
        mujoco.mjr_readPixels(buf, None, fr._rect, fr._con)
    render_only_fps = len(rows) / (time.perf_counter() - t0)
    fr.close()

    with tempfile.TemporaryDirectory() as tmp:
        w = _Writer(Path(tmp) / "enc.mp4", fps, False, (opts.width, opts.height))
        t0 = time.perf_counter()
        for f in drawn:
            w.append(f)
        w.close()
        encode_fps = len(drawn) / (time.perf_counter() - t0)

        o = VideoOptions.from_args(Path(tmp) / "e2e.mp4", fps, size, "track", speed)
        t0 = time.perf_counter()
        write_video(setup.vehicle.mjmodel, rows, dim, o, name, curve)
        e2e_fps = len(rows) / (time.perf_counter() - t0)
    return {"scenario": name, "size": size, "frames": len(rows), "render_fps": render_fps,
            "render_only_fps": render_only_fps, "encode_fps": encode_fps, "end_to_end_fps": e2e_fps,
            "ratio": e2e_fps / render_fps}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", action="store_true")
    p.add_argument("--frames", type=int, default=150)
    p.add_argument("--size", default="640x480")
    args = p.parse_args()
    results = [bench(n, path, args.frames, args.size) for n, path in CASES.items()]
    out = results[0] if len(results) == 1 else {"cases": results}
    print(json.dumps(out, indent=2) if args.json else out)


if __name__ == "__main__":
    main()
