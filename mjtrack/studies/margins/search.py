"""A margins search: each direction (and each ray) bracketed, every level of a stage run at once.

Each path (a direction, or a ray through two or more directions) is a ``levels.Bracket`` over
t in [0, 1]. A level is one run at that point, or, when the file has a ``[vary]`` box, a search of
the box for the worst case there (one trial of the falsification default, ``budget`` runs, stopped
at its first violation). Every path advances at once: each round asks every open level for its
next generation, runs them all on the campaign's executors, and tells each its results in ask
order. Samples are numbered in that order, so the table, the brackets and the witnesses are the
same for any worker count and either backend; ``--resume`` replays the rounds and takes a row on
disk wherever its values are the ones asked for, as ``mjtrack falsify`` does.

"held" means no violation found at this budget, not a proof (``HELD_MEANS``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...support import _signals
from ..campaign import Session, _Bar
from ..campaign.store import cells
from ..falsify.optimizers import NO_ROBUSTNESS, make
from ..falsify.search import ROBUSTNESS, EvaluationStore, robustness, row_values, run_session
from ...outputs import files
from .levels import SCAN, SPLIT, UNDECIDED, Bracket, outcome
from .spec import Margins

RESULT, EVALUATIONS, WITNESSES = "margins.json", "evaluations.csv", "witnesses"
HELD_MEANS = "held: no violation found at this budget, not a proof"


def figure_names(m) -> tuple[str, ...]:
    """The figures of a two-direction search: one region per objective."""
    return ("region.png",) if len(m.objectives) == 1 else tuple(f"region-{o}.png" for o in m.objectives)


class MarginStore(EvaluationStore):
    """evaluations.csv of a margins search: each row also says its path, its level and its generation."""

    where = ("path", "level", "generation")


def ray_points(k: int, dim: int) -> np.ndarray:
    """``k`` points of the directions' cube's far boundary {t in [0, 1]^dim : max t = 1}, spread evenly.

    Two directions: evenly along the boundary's two edges, (1, s) then (s, 1), avoiding the axes
    (each direction is its own search). More: a Sobol point of each face in turn."""
    if dim == 2:
        out = []
        for j in range(k):
            a = 2.0 * (j + 0.5) / k  # arc length along (1, 0) -> (1, 1) -> (0, 1)
            out.append([1.0, a] if a <= 1.0 else [2.0 - a, 1.0])
        return np.array(out)
    from scipy.stats import qmc

    face = qmc.Sobol(dim - 1, scramble=False).random(max(1, -(-k // dim)) + 1)[1:]  # skip the all-zero point
    out = []
    for j in range(k):
        f, p = j % dim, face[j // dim]
        out.append(np.insert(p, f, 1.0))
    return np.array(out)


@dataclass
class Path_:
    """One direction or ray for one objective: ``weights[i]`` is how far direction i moves at s = 1."""

    name: str
    kind: str
    weights: np.ndarray
    bracket: Bracket
    objective: str
    levels: dict = field(default_factory=dict)
    simulations: int = 0


def _paths(m: Margins) -> list[Path_]:
    """Every direction, then every ray, for each objective (named ``NAME--OBJECTIVE`` where there are several)."""
    n = len(m.directions)
    shapes = []
    for i, d in enumerate(m.directions):
        w = np.zeros(n)
        w[i] = 1.0
        shapes.append((d.name, "direction", w, d.t_tolerance, None if d.lattice is None else len(d.lattice)))
    for k, p in enumerate(ray_points(m.rays, n) if m.rays else []):
        tols = [d.t_tolerance / w for d, w in zip(m.directions, p) if w > 0 and d.lattice is None]
        lattices = [len(d.lattice) for d, w in zip(m.directions, p) if w > 0 and d.lattice is not None]
        shapes.append((f"ray{k}", "ray", p, min(tols) if tols else 1.0 / (max(lattices) - 1), None))
    return [Path_(name if len(m.objectives) == 1 else f"{name}--{o}", kind, w, Bracket(tol, points), o)
            for o in m.objectives for name, kind, w, tol, points in shapes]


def point_values(m: Margins, weights: np.ndarray, s: float) -> dict:
    """The directions' keys at s along a path: each key's nominal value moved by every direction on it."""
    out = {}
    for d in m.directions:
        out.setdefault(d.key, d.start if np.ndim(d.start) == 0 else list(d.start))
    moving = [d.key for d, w in zip(m.directions, weights) if w != 0]
    for d, w in zip(m.directions, weights):
        if w == 0:
            continue
        if d.lattice is not None or moving.count(d.key) == 1:  # the key's own value, exact at the ends
            out[d.key] = d.value(s * w)
        else:
            out[d.key] = (float(out[d.key] + d.step(s * w)) if np.ndim(d.start) == 0 else
                          [float(a + b) for a, b in zip(out[d.key], d.step(s * w))])
    return out


class _Level:
    """One level of one path: one run, or a worst-case search of [vary]'s box with ``budget`` runs."""

    def __init__(self, m: Margins, path: Path_, s: float, trial: int):
        self.m, self.path, self.s, self.fixed = m, path, s, point_values(m, path.weights, s)
        self.opt = (None if m.space is None else
                    make(m.optimizer, m.space.dim, m.population, m.camp.seed, trial, nominal=m.nominal))
        self.used, self.generation, self.pending = 0, 0, None
        self.rows: list[tuple[int, float, str]] = []  # (sample, robustness, status) in ask order
        self.first: int | None = None  # the first violating sample

    @property
    def done(self) -> bool:
        return self.first is not None or self.used >= self.m.budget

    def ask(self, alloc) -> list[tuple[int, dict]]:
        if self.done:
            return []
        if self.opt is None:
            xs, values = [None], [dict(self.fixed)]
        else:
            xs = self.opt.ask()
            xs = xs[:self.m.budget - self.used]
            values = [{**self.fixed, **self.m.space.values(x)} for x in xs]
        self.pending = (xs, [(alloc(), v) for v in values])
        return self.pending[1]

    def tell(self, rs: list[tuple[float, str]]) -> None:
        xs, tasks = self.pending
        for (i, _), (r, status) in zip(tasks, rs):
            self.rows.append((i, r, status))
            self.used += 1
            if self.first is None and r < 0:
                self.first = i
        if self.opt is not None and not self.done and len(xs) == len(rs):
            self.opt.tell(xs, [r if math.isfinite(r) else NO_ROBUSTNESS for r, _ in rs])
        self.generation += 1
        self.pending = None

    @property
    def outcome(self) -> str:
        return outcome((r, status) for _, r, status in self.rows)

    @property
    def worst(self) -> int | None:
        """The sample of smallest robustness (the first violation where there is one)."""
        if self.first is not None:
            return self.first
        finite = [(r, i) for i, r, _ in self.rows if math.isfinite(r)]
        return min(finite)[1] if finite else None

    def robustness_min(self) -> float | None:
        finite = [r for _, r, _ in self.rows if math.isfinite(r)]
        return min(finite) if finite else None


def planned(m: Margins) -> int:
    """An upper bound on the runs of the search (the table's sample numbers stay below it): each path's scan,
    then SPLIT - 1 levels a stage, each level at most ``budget`` runs."""
    per_path = (SCAN + 1 + (SPLIT - 1) * (p.bracket.stages_at_most() - 1) for p in _paths(m))
    return sum(per_path) * m.budget


def search(m: Margins, ses: Session, bar: _Bar) -> list[Path_]:
    """Bracket every path; returns them with their levels."""
    store, header = ses.store, ses.store.header
    varied = slice(header.index("seed") + 1, header.index(ROBUSTNESS))
    s_col = header.index("status")
    paths = _paths(m)
    paths_of = {p.name: p for p in paths}
    counter, trials = iter(range(m.camp.total)), iter(range(m.camp.total))

    def stage(p: Path_) -> list[_Level]:
        new = []
        for s in p.bracket.next():
            p.levels[s] = lv = _Level(m, p, s, trial=next(trials))
            new.append(lv)
        return new

    open_levels = [lv for p in paths for lv in stage(p)]
    while open_levels:
        asked = [(lv, lv.ask(lambda: next(counter))) for lv in open_levels]
        tasks = [t for _, ts in asked for t in ts]
        todo = []
        for i, values in tasks:
            old = store.rows.get(i)
            if old is None or old[varied] != cells({"sample": i, **values}, m.camp, header)[varied]:
                todo.append((i, values))
        where = {i: (lv.path.name, lv.s, lv.generation) for lv, ts in asked for i, _ in ts}

        def on_done(out):
            name, s, gen = where[out.sample]
            out.row.update(path=name, level=s, generation=gen)
            out.row[ROBUSTNESS] = robustness(paths_of[name].objective, out.row)
            with _signals.deferred():  # an interrupt waits until the row is on disk
                store.append(out)
                bar.update()

        ses.executor.run(todo, on_done)
        for lv, ts in asked:
            lv.tell([(store.robustness_of(i, lv.path.objective), store.rows[i][s_col]) for i, _ in ts])
            lv.path.simulations += len(ts)
        for lv in open_levels:  # every outcome of the round first, then each path's next stage
            if lv.done:
                lv.path.bracket.record(lv.s, lv.outcome)
        still = [lv for lv in open_levels if not lv.done]
        busy = {id(lv.path) for lv in still}
        for p in paths:
            if id(p) not in busy and any(lv.path is p for lv in open_levels):
                still += stage(p)
        open_levels = still
    return paths


def _row(ses: Session, sample: int) -> dict:
    return dict(zip(ses.store.header, ses.store.rows[sample]))


def scenario_text(m: Margins, ses: Session, sample: int, title: str) -> str:
    """The run of ``sample`` as a scenario file that ``mjtrack run`` reruns, with a first line saying what it is."""
    from ...inputs import scenario as scenario_mod
    from ..campaign.sample import scenario_for

    row = _row(ses, sample)
    raw, _, _ = scenario_for(m.camp, sample, row_values(m.camp, row))
    raw["name"] = f"{m.camp.name}-{title.split(':')[0]}"
    plant = "" if m.camp.plant == "mujoco" else f" --plant {m.camp.plant}"
    head = (f"# Margins {m.camp.name!r}, {title} (robustness of its objective: {row[ROBUSTNESS] or 'none'}).\n"
            f"# Rerun it: mjtrack run THIS_FILE --out DIR{plant}\n")
    return head + scenario_mod.dumps(raw)


def _value(m: Margins, p: Path_, s: float | None):
    if s is None:
        return None
    v = point_values(m, p.weights, s)
    if p.kind == "direction":
        d = m.directions[int(np.argmax(p.weights))]
        return v[d.key]
    return v


def summarize(m: Margins, paths: list[Path_], ses: Session) -> tuple[dict, dict[str, bytes]]:
    """margins.json's record, and the witness files (name -> text) it names."""
    files: dict[str, bytes] = {}
    entries = {"direction": [], "ray": []}
    for p in paths:
        b = p.bracket
        h, c = b.held_up_to, b.broken_at
        entry = {"name": p.name, "objective": p.objective}
        if p.kind == "direction":
            d = m.directions[int(np.argmax(p.weights))]
            entry.update(key=d.key, **{"from": _value(m, p, 0.0), "to": _value(m, p, 1.0)},
                         lattice=d.lattice is not None)
        else:
            entry.update(weights={d.name: float(w) for d, w in zip(m.directions, p.weights)},
                         **{"from": _value(m, p, 0.0), "to": _value(m, p, 1.0)})
        witness = held = None
        if c is not None:
            witness = f"{WITNESSES}/{p.name}-broken.toml"
            files[witness] = scenario_text(m, ses, p.levels[c].worst, f"{p.name}: the run that violates it at "
                                                                      f"s = {c:.6g}").encode()
        if h is not None and p.levels[h].worst is not None:
            held = f"{WITNESSES}/{p.name}-held.toml"
            files[held] = scenario_text(m, ses, p.levels[h].worst, f"{p.name}: the worst run found at the farthest "
                                                                   f"level that held, s = {h:.6g}").encode()
        undecided = min((s for s, lv in p.levels.items() if lv.outcome == UNDECIDED), default=None)
        entry.update(held_up_to=_value(m, p, h), broken_at=_value(m, p, c), s_held=h, s_broken=c,
                     witness=witness, held_scenario=held, simulations=p.simulations, monotone=b.monotone,
                     undecided_at=_value(m, p, undecided),
                     levels=[{"s": s, "value": _value(m, p, s), "outcome": lv.outcome,
                              "robustness_min": lv.robustness_min(), "runs": lv.used}
                             for s, lv in sorted(p.levels.items())])
        entries[p.kind].append(entry)
    used = {i for p in paths for lv in p.levels.values() for i, _, _ in lv.rows}  # not a stale row a resume kept
    rec = {"margins": m.camp.name, "scenario": m.camp.scenario, "objectives": list(m.objectives),
           "held_means": HELD_MEANS,
           "tolerance": m.tolerance, "budget": m.budget, "optimizer": m.optimizer if m.space is not None else None,
           "plant": m.camp.plant, "seed": m.camp.seed, "directions": entries["direction"], "rays": entries["ray"],
           "simulated": len(used), "status_counts": ses.store.counts_of(used), "provenance": ses.meta.get("provenance")}
    return rec, files


def run(m: Margins, out_arg: str, workers: int | None = None, scheduler: str | None = None, resume: bool = False,
        force: bool = False, quiet: bool = False, figures: bool = True, report: bool = True) -> dict:
    """Run (or resume) a margins search into ``out_arg``; returns the record written as margins.json (and, with
    ``report``, report.html)."""
    m.camp.samples = planned(m)

    def outputs(ses: Session, paths: list[Path_]) -> dict:
        result, written = summarize(m, paths, ses)
        files.makedirs(ses.out, WITNESSES)
        for name, data in written.items():
            files.write(ses.out, name, data)
        if figures and len(m.directions) == 2:
            from .figures import draw_region

            draw_region(ses.out, m, result)
        return result

    result = run_session(m.camp, out_arg, kind="margins", store_type=MarginStore,
                         search=lambda ses, bar: search(m, ses, bar), outputs=outputs, result_file=RESULT,
                         workers=workers, scheduler=scheduler, resume=resume, force=force, quiet=quiet)
    if report:
        from ...outputs import report as report_page

        report_page.write(Path(out_arg), "margins")
    return result


def describe(result: dict) -> str:
    """One line per direction: held up to, broken at; and what "held" means."""
    def shown(v) -> str:
        return f"{v:g}" if isinstance(v, float) else str(v)

    parts = []
    for d in result["directions"]:
        broke = "nothing broke" if d["broken_at"] is None else f"broke at {shown(d['broken_at'])}"
        held = "none held" if d["held_up_to"] is None else f"held up to {shown(d['held_up_to'])}"
        mono = "" if d["monotone"] else " (not monotone: a nearer level broke than one that held)"
        parts.append(f"{d['name']}: {held}, {broke}{mono}")
    rays = f"; {len(result['rays'])} rays" if result["rays"] else ""
    return (f"{result['margins']} ({', '.join(result['objectives'])}): " + "; ".join(parts) + rays +
            f"; {result['simulated']} simulations ({HELD_MEANS})")
