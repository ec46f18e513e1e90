"""The compiled closed loop (mjtrack.sim.loop): the same run as plain Python, segment by segment, with MuJoCo called from C."""

from __future__ import annotations

import ctypes
import json
import os
import subprocess
import sys

import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from conftest import ROOT, build, simulate
from mjtrack.sim import runner
from mjtrack.support._jit import JIT
from mjtrack.plants import engine

pytestmark = pytest.mark.physics

COMPILED = pytest.mark.skipif(not JIT, reason="checks the compiled path; MJTRACK_NO_JIT=1 runs only the Python one")


def _python_loop_log(name: str, *overrides: str) -> np.ndarray:
    """The log of a run with MJTRACK_NO_JIT=1: the same loop source, interpreted, with ctypes mj_step."""
    code = ("import json, sys\n"
            "sys.path.insert(0, 'tests')\n"
            "from conftest import simulate\n"
            f"r = simulate({name!r}, *{overrides!r})\n"
            "print(json.dumps([r.status, r.log.tolist()]))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=str(ROOT),
                          env={**os.environ, "MJTRACK_NO_JIT": "1"})
    status, log = json.loads(proc.stdout)
    assert status == "ok"
    return np.array(log, dtype=float)


@COMPILED
@pytest.mark.parametrize("name, overrides", [
    ("hovercraft_unicycle", ("duration=2",)),
    # the added-mass completion: a cfunc in mjcb_control here, the Python callback there
    ("auv_helix", ("duration=2", "disturbance.sensor_noise.velocity=0.01", "disturbance.input_delay=0.02")),
    ("ship_circle", ("duration=2",)),
])
def test_the_compiled_loop_and_the_python_loop_agree(name, overrides):
    compiled = simulate(name, *overrides)
    interpreted = _python_loop_log(name, *overrides)
    assert compiled.status == "ok"
    assert compiled.log.shape == interpreted.shape
    # One source run two ways: numba may order floating-point sums differently from the interpreter
    # (1e-15 per law call, measured); over 2 s of a stable loop that stays far below 1e-9.
    assert_allclose(compiled.log, interpreted, rtol=1e-9, atol=1e-9)


def test_segment_boundaries_change_nothing(monkeypatch):
    # The loop returns to Python every REFERENCE_CHUNK steps; a chunk of 7 makes hundreds of boundaries,
    # each between two control steps, two log rows, the delay line's pushes and the noise draws.
    over = ("duration=1.5", "disturbance.sensor_noise.position=0.01", "disturbance.input_delay=0.013",
            "output.log_rate=250")
    whole = simulate("hovercraft_unicycle", *over)
    monkeypatch.setattr(runner, "REFERENCE_CHUNK", 7)
    pieces = simulate("hovercraft_unicycle", *over)
    assert_array_equal(pieces.log, whole.log)
    assert (pieces.max_position_error, pieces.theorem1) == (whole.max_position_error, whole.theorem1)


def test_a_progress_callback_sees_every_segment(monkeypatch):
    monkeypatch.setattr(runner, "REFERENCE_CHUNK", 100)
    seen = []
    setup = build("hovercraft_unicycle", "duration=1")
    runner.run(setup, runner.make_plant(setup, "mujoco"), progress=lambda k, n: seen.append((k, n)))
    assert seen == [(k, 1000) for k in range(100, 1001, 100)]


@COMPILED
@pytest.mark.parametrize("name", ["auv_helix", "ship_circle"])
def test_the_compiled_completion_is_the_python_one(name):
    # Two copies of one simulation, one stepped with the Python callback, one with the cfunc: the same
    # compiled arithmetic either way, so the same bits.
    setup = build(name)
    plants = [runner.make_plant(setup, "mujoco") for _ in range(2)]
    for p in plants:
        p.reset(setup.qpos0, setup.qvel0)
        p.data.ctrl[:] = 0.3
    assert plants[1].completion.compiled
    with plants[0].completion.installed():
        for _ in range(300):
            mujoco.mj_step(plants[0].model, plants[0].data)
    with plants[1].completion.stepping():
        for _ in range(300):
            engine.mj_step_ctypes(plants[1].model._address, plants[1].data._address)
    assert_array_equal(plants[1].data.qpos, plants[0].data.qpos)
    assert_array_equal(plants[1].data.qvel, plants[0].data.qvel)
    assert abs(plants[0].data.qvel).max() > 0.01  # it moved


def test_field_offsets_find_mjdatas_own_arrays():
    m = mujoco.MjModel.from_xml_path(str(ROOT / "models" / "auv_scene.xml"))
    d = mujoco.MjData(m)
    names = ("qpos", "qvel", "M", "qfrc_applied", "xmat")
    offsets = engine.field_offsets(d, names)
    assert offsets is not None
    for name, off in zip(names, offsets):
        assert ctypes.c_void_p.from_address(d._address + off).value == getattr(d, name).ctypes.data
    d2 = mujoco.MjData(m)  # the layout is the struct's, not one instance's
    assert engine.field_offsets(d2, names) == offsets
    assert ctypes.c_void_p.from_address(d2._address + offsets[0]).value == d2.qpos.ctypes.data


def test_field_offsets_search_a_snapshot_not_the_live_heap(monkeypatch):
    # Past mjData's struct the search reads the heap, where np.isin's own temporaries may land: a live view
    # changed inside isin, which then indexed past its table (IndexError in test_auv once, on a fresh machine).
    # Each block it searches must be a copy that nothing else can write.
    m = mujoco.MjModel.from_xml_path(str(ROOT / "models" / "auv_scene.xml"))
    d = mujoco.MjData(m)
    seen = []
    isin = np.isin

    def spy(block, want, **kw):
        seen.append(block.flags.writeable or not isinstance(block.base, bytes))
        return isin(block, want, **kw)

    monkeypatch.setattr(engine.np, "isin", spy)
    monkeypatch.setattr(engine, "_OFFSETS", {})
    assert engine.field_offsets(d, ("qpos", "qvel", "M")) is not None
    assert seen and not any(seen)


def test_the_control_callback_is_restored_after_the_block():
    slot = ctypes.c_void_p.in_dll(engine.LIB, "mjcb_control")
    before = slot.value
    with pytest.raises(RuntimeError):
        with engine.control_callback(12345):
            assert slot.value == 12345
            raise RuntimeError
    assert slot.value == before


@COMPILED
def test_after_a_run_the_cache_is_warm():
    # The CLI's "compiling (first run only)" note keys on numba's index files of law_of and advance.
    from mjtrack.support._jit import cache_is_cold

    simulate("hovercraft_unicycle", "duration=0.01")
    assert not cache_is_cold()


@COMPILED
def test_both_plants_run_one_compiled_loop():
    # numba compiles advance once per tuple of argument types. The ODE plant's stand-in for MjData's
    # warning counters must type as MuJoCo's strided view (layout 'A'), or its first run compiles the
    # whole loop a second time (8-20 s a vehicle, in every cold process: docs/speed.md).
    from mjtrack.support import specialise

    setup = build("hovercraft_unicycle", "duration=0.01")
    loop = specialise.for_vehicle(specialise.LOOP, setup.controller_model, specialise.LAW_LOOP)
    assert runner.run(setup, runner.make_plant(setup, "mujoco")).status == "ok"
    after_mujoco = set(loop.advance.signatures)
    assert runner.run(setup, runner.make_plant(setup, "ode")).status == "ok"
    assert set(loop.advance.signatures) == after_mujoco


def test_a_warning_mujoco_did_not_count_still_ends_the_run_as_not_ok(monkeypatch):
    # Warnings reach the runner two ways: MjData's counters, read every step inside the loop, and the
    # texts MuJoCo's handler appends to the plant's own list, read between segments. A text with no
    # count (mju_warning called directly) in a run shorter than one segment is seen only at its end.
    setup = build("hovercraft_unicycle", "duration=0.5")
    plant = runner.make_plant(setup, "mujoco")
    real_reset = plant.reset

    def reset_then_warn(qpos, qvel):
        real_reset(qpos, qvel)
        engine.LIB.mju_warning(b"a warning with no counter")  # libmujoco's own: the handler, no counter

    monkeypatch.setattr(plant, "reset", reset_then_warn)
    result = runner.run(setup, plant)
    assert plant.warnings == ["a warning with no counter"]
    assert result.status == "diverged" and "a warning with no counter" in result.message


def test_the_loops_settings_are_named_once_and_filled_by_name():
    # loop.py's index constants and loopdata's names are one list: a setting added to one and not the
    # other, or out of order, would make the runner fill the wrong slot.
    from mjtrack.sim import loop as template
    from mjtrack.sim import loopdata

    for names in (loopdata.INT_SETTINGS, loopdata.FLOAT_SETTINGS, loopdata.INT_STATE, loopdata.FLOAT_STATE):
        assert [getattr(template, n.upper()) for n in names] == list(range(len(names)))
    assert (template.N_SI, template.N_S) == (len(loopdata.INT_STATE), len(loopdata.FLOAT_STATE))
    values = {n: i + 1 for i, n in enumerate(loopdata.INT_SETTINGS + loopdata.FLOAT_SETTINGS)}
    cfg, cfgf = loopdata.settings(**values)
    assert cfg[template.BUILTIN] == values["builtin"] and cfgf[template.MARKER_Z] == values["marker_z"]
    with pytest.raises(TypeError, match=r"missing or unknown: \['builtin', 'wobble'\]"):
        loopdata.settings(**{k: v for k, v in values.items() if k != "builtin"}, wobble=1)


def test_the_closed_flows_constants_are_named_once_and_packed_by_name():
    # closedflow's Ki: the index constants are INT_CONSTANTS' names, and closed_loop_constants puts each value
    # at its name's index (a swap of two in the declaration or the packing reads the layout as NQ, say).
    from mjtrack import vehicles
    from mjtrack.sim import closedflow

    names = closedflow.INT_CONSTANTS
    assert [getattr(closedflow, n.upper()) for n in names] == list(range(len(names)))
    vehicle = vehicles.load("auv").model
    nact, nin = 5, 1 + vehicle.G2.shape[1]
    A, lo = np.ones((nin, nact)), np.zeros(nact)
    K, Ki = closedflow.closed_loop_constants(vehicle, 1, 7, np.zeros(3), True, A, A.T, lo, lo + 1, False)
    assert Ki.tolist() == [{"layout": 1, "nq": 7, "nu2": vehicle.G2.shape[1], "nact": nact, "clip": 0,
                            "has_current": 1}[n] for n in names]
