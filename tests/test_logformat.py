"""log.csv's row: one declaration (logformat.ROW) names its columns, and each column holds what its name says."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import build
from mjtrack.sim import loop
from mjtrack.support.logformat import ROW, log_columns, row_layout


def _rotation(dim, angles):
    """R (body to world) for the planar heading or for (roll, pitch, yaw), R = Rz(yaw) Ry(pitch) Rx(roll)."""
    if dim == 2:
        c, s = math.cos(angles[0]), math.sin(angles[0])
        return np.array([[c, -s], [s, c]])
    roll, pitch, yaw = angles
    return Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()


@pytest.mark.parametrize("dim", [2, 3])
def test_log_row_writes_each_column_what_its_name_says(dim):
    # Every input distinct, every column checked by its name: two blocks swapped in ROW, in log_columns' naming
    # or in log_row's writes, or a block shifted by one, puts some value under another's name.
    rng = np.random.default_rng(41)
    n_u2, actuators = (1, ("fan_s", "fan_p")) if dim == 2 else (3, ("a", "b", "c", "d", "e"))
    angles = (0.7,) if dim == 2 else (0.3, -0.4, 1.1)
    R = _rotation(dim, angles)
    p = rng.uniform(-5, 5, dim)
    if dim == 2:
        qpos = np.concatenate([p, angles, rng.uniform(-1, 1, 2)])  # two joints past the vehicle's own
        qvel = rng.uniform(-1, 1, 5)
    else:
        x, y, z, w = Rotation.from_matrix(R).as_quat()
        qpos = np.concatenate([p, [w, x, y, z], rng.uniform(-1, 1, 2)])
        qvel = rng.uniform(-1, 1, 8)
    ref, u, ctrl, t = rng.uniform(-3, 3, (4, dim)), rng.uniform(-9, 9, 1 + n_u2), rng.uniform(-2, 2, len(actuators)), 4.25
    columns = log_columns(dim, actuators, len(qpos), n_u2)
    row = np.full(len(columns), np.nan)
    loop.log_row(row, 0 if dim == 2 else 1, dim, t, qpos, qvel, ref, u, ctrl)
    got = dict(zip(columns, row))

    axes = "xyz"[:dim]
    v, w = R.T @ qvel[:dim], qvel[2:3] if dim == 2 else qvel[3:6]
    want = {"t": t, **dict(zip(("yaw",) if dim == 2 else ("roll", "pitch", "yaw"), angles)),
            **dict(zip(("u", "v", "w"), v)), **dict(zip(("r",) if dim == 2 else ("p", "q", "r"), w)),
            "u1": u[0], **{f"u2_{i}": x for i, x in enumerate(u[1:])},
            **{f"ctrl_{a}": x for a, x in zip(actuators, ctrl)}, **{f"qpos_{i}": x for i, x in enumerate(qpos)},
            "V3": np.nan, "V3_dot": np.nan, "sigma_min_B": np.nan}  # the law's terms: the runner's to fill
    for i, a in enumerate(axes):
        want.update({a: p[i], f"{a}_d": ref[0, i], f"{a}dot_d": ref[1, i], f"e_{a}": (R.T @ (p - ref[0]))[i]})
    assert sorted(want) == sorted(columns) and len(set(columns)) == len(columns)
    for name in columns:
        assert got[name] == pytest.approx(want[name], rel=1e-12, abs=1e-12, nan_ok=True), name


def test_the_rows_blocks_tile_the_row_and_name_its_columns():
    # row_layout's blocks follow ROW's order without gaps, and log_columns gives each block its size of names.
    dim, actuators, nq, n_u2 = 3, ("a", "b", "c", "d"), 7, 3
    where, columns = row_layout(dim, n_u2, len(actuators), nq), log_columns(dim, actuators, nq, n_u2)
    assert list(where) == [b for b, _ in ROW]
    assert [start for start, _ in where.values()] == [0, *(stop for _, stop in list(where.values())[:-1])]
    assert columns[slice(*where["ctrl"])] == [f"ctrl_{a}" for a in actuators]
    assert columns[slice(*where["qpos"])] == [f"qpos_{i}" for i in range(nq)] and len(columns) == where["qpos"][1]


@pytest.mark.physics
def test_the_laws_terms_land_in_their_named_columns_of_a_real_run(tmp_path):
    # The runner fills V3, V3_dot and sigma_min_B by name after the loop: read back from log.csv by its header,
    # the first row's are the law's own at the initial state, and V3(0) and the smallest sigma_min_B the summary's.
    from mjtrack.cli import main
    from mjtrack.plants.base import layout_for

    out = tmp_path / "run"
    assert main(["run", "hovercraft_unicycle", "--out", str(out), "--set", "duration=0.3", "--no-figures",
                 "--no-report", "--quiet"]) == 0
    with open(out / "log.csv") as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = np.array([[float(x) for x in r] for r in reader])
    col = {name: rows[:, i] for i, name in enumerate(header)}
    setup = build("hovercraft_unicycle", "duration=0.3")
    st = layout_for(setup.vehicle.model.dim).from_generalized(0.0, setup.qpos0, setup.qvel0)
    first = setup.law(setup.reference(0.0), st.p, st.R, st.v, st.w)
    for name in ("V3", "V3_dot", "sigma_min_B"):
        assert col[name][0] == pytest.approx(getattr(first, name), rel=1e-12), name
    summary = json.loads((out / "summary.json").read_text())
    assert col["V3"][0] == pytest.approx(summary["theorem1"]["V3_0"], rel=1e-12)
    assert np.nanmin(col["sigma_min_B"]) == pytest.approx(summary["min_sigma_B"], rel=1e-2)


@pytest.mark.physics  # two 0.5 s runs, one per layout
@pytest.mark.parametrize("name", ["hovercraft_unicycle", "quadrotor_helix"])
def test_the_loops_frames_are_the_rows_frame_rows_rebuilds_from_the_log(name):
    # frames.npy's row has one declaration (logformat.FRAME): the compiled loop writes it and a run saved
    # without frames is rebuilt from its log by video.frame_rows. Where both exist they must agree, block by
    # block, or a video drawn from one shows another run than one drawn from the other.
    from mjtrack.outputs.video import frame_rows
    from mjtrack.sim import runner
    from mjtrack.support.logformat import frame_layout

    setup = build(name, "duration=0.5")
    res = runner.run(setup, runner.make_plant(setup, "mujoco"), frame_every=setup.log_every)
    dim = setup.vehicle.model.dim
    rebuilt = frame_rows(res.columns, res.log, dim)
    at = {t: i for i, t in enumerate(res.frames[:, 0])}
    both = [(at[t], j) for j, t in enumerate(rebuilt[:, 0]) if t in at]
    assert len(both) >= 10
    layout = frame_layout(dim, sum(c.startswith("qpos_") for c in res.columns))
    assert res.frames.shape[1] == rebuilt.shape[1] == layout["qpos"][1]
    for block, (start, stop) in layout.items():
        for i, j in both:
            # err: the loop's distance ||p - p_d|| and the log's ||R'(p - p_d)||, equal but for rounding
            np.testing.assert_allclose(res.frames[i, start:stop], rebuilt[j, start:stop], rtol=1e-12, atol=1e-13,
                                       err_msg=block)
