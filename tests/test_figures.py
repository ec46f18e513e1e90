"""Theorem 1 drawn: the figure's artists hold the log's columns and the summary's values, computed here apart."""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from numpy.testing import assert_allclose

from mjtrack.outputs.figures import THEOREM1, Log, drawable, malformed, theorem1_figure
from mjtrack.support.logformat import log_columns

from conftest import rehash, run_cli

EPS, LAM, V0 = 0.5, 0.8, 2.0
VINF = EPS ** 2 / 2


def _log(dim=2):
    """A log whose columns are distinct analytic curves, so a line drawn from the wrong one shows."""
    cols = log_columns(dim, ("a", "b"), 3, 1 if dim == 2 else 3)
    t = np.linspace(0.0, 4.0, 41)
    data = np.zeros((t.size, len(cols)))
    data[:, cols.index("t")] = t
    for i, a in enumerate("xyz"[:dim]):
        data[:, cols.index(f"e_{a}")] = (i + 1) * 0.3 * np.exp(-t) + 0.01 * i
    data[:, cols.index("V3")] = V0 * np.exp(-1.3 * t) + 0.05
    return Log(cols, data)


def _record(err_fail=None, dec_fail=None, holds=True):
    part = {"holds": err_fail is None, "margin_min": 0.25, "t_first_violation_s": err_fail}
    return {"plant": "mujoco", "loop": "sampled", "epsilon_m": EPS, "lambda_per_s": LAM, "V3_0": V0, "V3_limit": VINF,
            "certified": True, "holds": holds, "error_bound": part,
            "decay": {"holds": dec_fail is None, "margin_min": -0.01 if dec_fail else 0.1, "t_first_violation_s": dec_fail}}


def _line(ax, starts):
    (line,) = [ln for ln in ax.lines if str(ln.get_label()).startswith(starts)]
    return line


@pytest.mark.parametrize("dim", [2, 3])
def test_the_figure_draws_the_logs_columns_and_the_theorems_curves(dim):
    log = _log(dim)
    fig = theorem1_figure(log, _record(), "case")
    a, b, m = fig.axes
    t = log["t"]
    err = np.sqrt(sum(log[f"e_{x}"] ** 2 for x in "xyz"[:dim]))
    env = np.sqrt(EPS ** 2 + (2 * V0 - EPS ** 2) * np.exp(-LAM * t))  # the envelope, from Theorem 1 directly
    bound = VINF + (V0 - VINF) * np.exp(-LAM * t)  # (14)
    printed = V0 * np.exp(-LAM * t) + VINF  # (15) as printed
    for ax, starts, want in ((a, r"$\|e\|", err), (a, "envelope", env), (b, "$V_3$ (log", log["V3"]),
                             (b, "(14)", bound), (b, "(15)", printed)):
        line = _line(ax, starts)
        assert_allclose(line.get_xdata(), t, rtol=0, atol=0)
        assert_allclose(line.get_ydata(), want, rtol=1e-14, err_msg=starts)
    assert _line(a, r"$\epsilon$").get_ydata()[0] == EPS and _line(b, r"$V_\infty").get_ydata()[0] == VINF
    assert_allclose(_line(m, "error bound").get_ydata(), (env - err) / env, rtol=1e-12)
    dec = _line(m, "decay").get_ydata()
    assert math.isnan(dec[0])  # (14) equals V3 at t = 0 by construction: the verdict starts after it
    assert_allclose(dec[1:], (bound[1:] - log["V3"][1:]) / bound[1:], rtol=1e-12)
    assert "least 25 % (every step)" in _line(m, "error bound").get_label()  # the verdict's minimum, not the rows'
    assert [ln for ax in fig.axes for ln in ax.lines if "first fails" in str(ln.get_label())] == []
    assert "holds" in a.get_title()


def test_each_first_violation_is_marked_on_every_panel():
    fig = theorem1_figure(_log(), _record(err_fail=1.5, dec_fail=0.25, holds=False), "case")
    for ax in fig.axes:
        xs = sorted(ln.get_xdata()[0] for ln in ax.lines if ln.get_linestyle() == "-." and ln.get_color() == "tab:red")
        assert xs == [0.25, 1.5]
    labels = [ln.get_label() for ln in fig.axes[2].lines]
    assert "error bound first fails, t = 1.5 s" in labels and "decay (14) first fails, t = 0.25 s" in labels
    assert "violated" in fig.axes[0].get_title()


@pytest.mark.parametrize("key, value", [("V3_0", "2"), ("epsilon_m", float("nan")), ("lambda_per_s", True),
                                        ("holds", "yes"), ("plant", 3), ("decay", None),
                                        ("error_bound", {}), ("decay", {"t_first_violation_s": None}),
                                        ("error_bound", {"t_first_violation_s": "1", "margin_min": 0.1})])
def test_a_record_not_of_mjtracks_form_is_named_and_not_drawn(key, value):
    record = {**_record(), key: value}
    assert malformed(_record()) is None and malformed(record).split(".")[0] == key  # pass 12: {} was a KeyError
    assert drawable(record) is (key == "V3_0" and value is None)
    assert not drawable(None) and not drawable({**_record(), "V3_0": None})


@pytest.mark.physics
def test_every_run_draws_its_verdict_and_the_report_shows_it(tmp_path, capsys):
    # 2 s of Example 1: the law runs, so there is a verdict to draw; the figure's lines are the files' own.
    out = tmp_path / "r"
    code, _, _ = run_cli(["run", "hovercraft_unicycle", "--out", str(out), "--set", "duration=2"], capsys)
    assert code == 0 and (out / "figures" / THEOREM1).is_file()
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 3 and "theorem1.png" in html

    summary = json.loads((out / "summary.json").read_text())
    cols = (out / "log.csv").read_text().splitlines()[0].split(",")
    data = np.loadtxt(out / "log.csv", delimiter=",", skiprows=1)
    fig = theorem1_figure(Log(cols, data), summary["theorem1"], "r")
    assert_allclose(_line(fig.axes[1], "$V_3$ (log").get_ydata(), data[:, cols.index("V3")], rtol=0)
    assert _line(fig.axes[0], r"$\epsilon$").get_ydata()[0] == summary["theorem1"]["epsilon_m"]

    # mjtrack plot redraws it, and refuses a summary whose record it cannot draw, by name, writing nothing
    summary["theorem1"]["V3_0"] = "1.0"
    (out / "summary.json").write_text(json.dumps(summary))
    rehash(out, "summary.json")  # as a user who hands the directory on can: else plot refuses it as edited
    (out / "figures" / THEOREM1).unlink()
    code, _, err = run_cli(["plot", str(out)], capsys)
    assert code == 2 and "theorem1.V3_0" in err and len(err.strip().splitlines()) == 1
    assert not (out / "figures" / THEOREM1).exists()


def test_a_campaigns_landscape_is_each_checks_robustness_at_each_varied_keys_value():
    from matplotlib.colors import to_rgb

    from mjtrack.outputs.figures import VIOLATION
    from mjtrack.studies.campaign.report import robustness_figure
    from mjtrack.studies.campaign.worker import REQUIREMENT

    header = ["sample", "seed", "controller.rate", "vehicle.kind", "status", "message",
              "theorem1.error_bound.robustness", "theorem1.decay.robustness", f"{REQUIREMENT}settles"]
    rate = [10.0, 20.0, 40.0, 80.0, 160.0, 320.0]
    kind = ["b", "a", "b", "a", "b", "a"]
    err = ["0.4", "0.3", "-0.2", "0.0", "", "-0.0"]  # 0 and -0 hold (the verdict's r < 0); "" was not judged
    dec = ["0.1", "-2e-7", "0.5", "-1", "", "0.2"]
    req = ["", "", "", "", "", ""]  # a requirement no run decided: no panel row of its own
    rows = [dict(zip(header, [str(i), "1", str(rate[i]), kind[i], "ok", "", err[i], dec[i], req[i]]))
            for i in range(6)]
    fig = robustness_figure(header, rows, "c")
    panels = np.array(fig.axes).reshape(2, 2)  # (error bound, decay) x (rate, kind)
    for i, col in enumerate((err, dec)):
        for j, xs in enumerate((rate, [sorted(set(kind)).index(k) for k in kind])):
            got = {}
            for coll in panels[i, j].collections:
                red = tuple(coll.get_facecolor()[0][:3]) == to_rgb(VIOLATION)
                for x, y in coll.get_offsets():
                    got[(float(x), float(y))] = red
            want = {(float(xs[k]), float(col[k])): float(col[k]) < 0 for k in range(6) if col[k] != ""}
            assert got == want, (i, j)
    assert panels[0, 1].get_xticklabels()[0].get_text() == "a"  # a choice of strings: its values as ticks
    assert robustness_figure(header[:6] + header[8:], rows, "c") is None  # nothing judged: nothing to draw


def test_a_campaign_of_values_past_what_an_axis_can_hold_still_draws_and_says_so(tmp_path):
    # Pass 11: a [vary] magnitude of 1e308 (legal) ran every sample, then matplotlib's axis arithmetic
    # overflowed: a traceback, and no campaign.json or report.
    from matplotlib.figure import Figure

    from mjtrack.studies.campaign import report

    header = ["sample", "seed", "initial.position[0]", "initial.position[1]", "status", "message",
              "final_position_error_m", "theorem1.error_bound.robustness", "theorem1.decay.robustness"]
    rows = [dict(zip(header, [str(i), "1", x, y, st, "", fe, r, r])) for i, (x, y, st, fe, r) in enumerate([
        ("-5.4e307", "8.3e307", "diverged", "", "-1e308"), ("2.5e306", "9.9e307", "ok", "1e300", "1e308"),
        ("0.5", "-0.25", "ok", "0.1", "0.3")])]
    shown = {}
    real = Figure.savefig

    def keep(fig, *a, **k):  # the axis labels each figure was saved with
        shown[len(shown)] = [ax.get_xlabel() for ax in fig.axes]
        return real(fig, *a, **k)

    Figure.savefig = keep
    try:
        paths = report.write_figures(tmp_path, header, rows, {"campaign": "huge"})
    finally:
        Figure.savefig = real
    assert [p.name for p in paths] == list(report.FIGURES) and all(p.stat().st_size > 1000 for p in paths)
    labels = [lab for labs in shown.values() for lab in labs]
    assert "initial.position[0] (m); 2 runs past |1e+15| not drawn" in labels


def test_norms_stay_finite_where_the_rows_are():
    from mjtrack.support.geometry import norms

    e = np.array([[3.0, 4.0], [5e307, 8e307], [-1e308, 1e308], [np.inf, 1.0], [np.nan, 1.0], [0.0, 0.0]])
    got = norms(e)
    assert got[0] == 5.0 and got[5] == 0.0
    assert got[1] == math.hypot(5e307, 8e307) and got[2] == math.hypot(1e308, 1e308)  # finite: 1.414e308
    assert np.isinf(got[3]) and np.isnan(got[4])
    normal = np.random.default_rng(1).normal(size=(200, 3))
    assert (norms(normal) == np.linalg.norm(normal, axis=1)).all()  # bit for bit where norm does not overflow


# --- pass 12: a user's text in a figure is drawn as written where it is no formula -------------------------

@settings(max_examples=150, deadline=None)
@given(name=st.text(alphabet=st.sampled_from(list("ab$\\^_{}x ")), min_size=1, max_size=16))
def test_no_users_text_can_fail_a_figure(name):
    # Pass 12: "x$\nope$" as a scenario's, a campaign's or a margins search's name, or a varied description,
    # failed the save (or tight_layout) after every simulation had run, and nothing was written.
    import io

    from mjtrack.outputs.figures import subplots

    fig, ax = subplots(figsize=(2, 2))
    ax.plot([0, 1], [0, 1], label=f"a{name}")  # a label starting "_" is no legend entry
    ax.set_title(name)
    ax.set_xlabel(name)
    ax.set_xticks([0, 1], [name, "ok"])
    ax.legend()
    fig.suptitle(name)
    fig.tight_layout()
    fig.savefig(io.BytesIO(), format="png", dpi=20)


def test_a_formula_of_mjtracks_stays_a_formula_and_a_broken_one_is_drawn_as_written():
    from mjtrack.outputs.figures import as_written, subplots

    fig, ax = subplots(figsize=(2, 2))
    good, bad = ax.set_title(r"$\|e\|$ [m]"), ax.set_xlabel("x$\\nope$")
    as_written(fig)
    assert good.get_parse_math() and not bad.get_parse_math()


def test_every_figure_of_mjtrack_is_made_through_the_one_figure_class():
    # the choke point holds only if no module makes a matplotlib figure of its own
    from conftest import ROOT

    found = [f"{p.relative_to(ROOT)}" for p in sorted((ROOT / "mjtrack").rglob("*.py"))
             if p.name != "figures.py" or p.parent.name != "outputs"
             if any(s in p.read_text() for s in ("matplotlib.figure", "pyplot", "plt.figure"))]
    assert found == [], found


@pytest.mark.physics
def test_a_run_named_like_a_broken_formula_writes_its_results(tmp_path, capsys):
    out = tmp_path / "r"
    code, _, err = run_cli(["run", "hovercraft_unicycle", "--out", str(out), "--set", 'name="x$\\nope$"',
                            "--set", "duration=0.2"], capsys)
    assert code == 0 and "Traceback" not in err, err
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["figure1_xy.png", "figure2_states.png", THEOREM1]
