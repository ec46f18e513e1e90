"""The survivors of the requirements measurement that are not equivalent, each applied alone: does a test kill it?

    python docs/tools/requirements_mutants.py

``python docs/tools/mutation_score.py requirements`` ran 1 in 4 of mjtrack/requirements.py's mutants on its test
selection (``MODULES``) before tests/test_requirements.py existed. These are the ones that survived it and are not
equivalent (docs/mutation.md lists the equivalent ones, with why): cosmic-ray's own edits, as text. Each is applied
to a copy of the checkout (``mutate.main``) and the selection is run, tests/test_requirements.py included.
"""

from __future__ import annotations

import shlex

from mutate import main
from mutation_score import MODULES

REQ = "mjtrack/requirements.py"
TESTS = shlex.split(MODULES["requirements"][1])
EDITS = [
    ('if "typing.io" not in sys.modules and sys.version_info >= (3, 13):',
     'if not "typing.io" not in sys.modules and sys.version_info >= (3, 13):'),  # _rtamt
    ('if "typing.io" not in sys.modules and sys.version_info >= (3, 13):',
     'if "typing.io" not in sys.modules and sys.version_info is (3, 13):'),  # _rtamt
    ('return _VAR_PREFIX + (f"{m[1]}__{m[2]}" if m else user)',
     'return _VAR_PREFIX + (f"{m[ 2]}__{m[2]}" if m else user)'),  # _rtamt_name
    ('@dataclass(frozen=True)',
     '@dataclass(frozen=False)'),  # module level
    ('return float(node.begin) * ast.U[b_unit] / ast.U["s"], math.inf',
     'return float(node.begin) & ast.U[b_unit] / ast.U["s"], math.inf'),  # _window
    ('return float(node.begin) * ast.U[b_unit] / ast.U["s"], math.inf',
     'return float(node.begin) // ast.U[b_unit] / ast.U["s"], math.inf'),  # _window
    ('return float(node.begin) * ast.U[b_unit] / ast.U["s"], math.inf',
     'return float(node.begin) >> ast.U[b_unit] / ast.U["s"], math.inf'),  # _window
    ('return float(node.begin) * ast.U[b_unit] / ast.U["s"], math.inf',
     'return float(node.begin) * ast.U[b_unit] | ast.U["s"], math.inf'),  # _window
    ('return float(node.begin) * ast.U[b_unit] / ast.U["s"], math.inf',
     'return float(node.begin) * ast.U[b_unit] % ast.U["s"], math.inf'),  # _window
    ('return float(node.begin) * ast.U[b_unit] / ast.U["s"], math.inf',
     'return float(node.begin) * ast.U[b_unit] - ast.U["s"], math.inf'),  # _window
    ('spans = [(lo + w[0], hi + w[1]) if w else (lo, max(hi, end))] * len(node.children)',
     'spans = [(lo ** w[0], hi + w[1]) if w else (lo, max(hi, end))] * len(node.children)'),  # walk
    ('spans = [(lo + w[0], hi + w[1]) if w else (lo, max(hi, end))] * len(node.children)',
     'spans = [(lo + w[ -1], hi + w[1]) if w else (lo, max(hi, end))] * len(node.children)'),  # walk
    ('spans[0] = (lo, hi + w[1]) if w else (lo, max(hi, end))',
     'spans[ -1] = (lo, hi + w[1]) if w else (lo, max(hi, end))'),  # walk
    ('spans[0] = (lo, hi + w[1]) if w else (lo, max(hi, end))',
     'spans[0] = (lo, hi / w[1]) if w else (lo, max(hi, end))'),  # walk
    ('spans[0] = (lo, hi + w[1]) if w else (lo, max(hi, end))',
     'spans[0] = (lo, hi * w[1]) if w else (lo, max(hi, end))'),  # walk
    ('spans[0] = (lo, hi + w[1]) if w else (lo, max(hi, end))',
     'spans[0] = (lo, hi + w[ 2]) if w else (lo, max(hi, end))'),  # walk
    ('spans = [(lo - w[1], hi - w[0]) if w else (min(lo, 0.0), hi)] * len(node.children)',
     'spans = [(lo - w[1], hi + w[0]) if w else (min(lo, 0.0), hi)] * len(node.children)'),  # walk
    ('spans = [(lo - w[1], hi - w[0]) if w else (min(lo, 0.0), hi)] * len(node.children)',
     'spans = [(lo - w[1], hi * w[0]) if w else (min(lo, 0.0), hi)] * len(node.children)'),  # walk
    ('spans = [(lo - w[1], hi - w[0]) if w else (min(lo, 0.0), hi)] * len(node.children)',
     'spans = [(lo - w[1], hi - w[ -1]) if w else (min(lo, 0.0), hi)] * len(node.children)'),  # walk
    ('spans[0] = (lo - w[1], hi) if w else (min(lo, 0.0), hi)',
     'spans[ 1] = (lo - w[1], hi) if w else (min(lo, 0.0), hi)'),  # walk
    ('spans[0] = (lo - w[1], hi) if w else (min(lo, 0.0), hi)',
     'spans[0] = (lo | w[1], hi) if w else (min(lo, 0.0), hi)'),  # walk
    ('spans[0] = (lo - w[1], hi) if w else (min(lo, 0.0), hi)',
     'spans[0] = (lo << w[1], hi) if w else (min(lo, 0.0), hi)'),  # walk
    ('spans[0] = (lo - w[1], hi) if w else (min(lo, 0.0), hi)',
     'spans[0] = (lo >> w[1], hi) if w else (min(lo, 0.0), hi)'),  # walk
    ('spans[0] = (lo - w[1], hi) if w else (min(lo, 0.0), hi)',
     'spans[0] = (lo - w[1], hi) if w else (min(lo, 1.0), hi)'),  # walk
    ('_TRIAL_VALUES = (1.0, 0.25, 3.0, -2.0)',
     '_TRIAL_VALUES = ( 2.0, 0.25, 3.0, -2.0)'),  # module level
    ('_TRIAL_VALUES = (1.0, 0.25, 3.0, -2.0)',
     '_TRIAL_VALUES = (1.0, 0.25, 4.0, -2.0)'),  # module level
    ('_TRIAL_VALUES = (1.0, 0.25, 3.0, -2.0)',
     '_TRIAL_VALUES = (1.0, 0.25, 3.0, not 2.0)'),  # module level
    ('why = " ".join(str(exc).replace("RTAMT Exception:", "").split()).split(" expecting ")[0]',
     'why = " ".join(str(exc).replace("RTAMT Exception:", "").split()).split(" expecting ")[ -1]'),  # _parse
    ('why[name] = f"{\', \'.join(s for s, x in data.items() if not np.isfinite(x).all())} not finite on the log"',
     'why[name] = f"{\', \'.join(s for s, x in data.items() if  np.isfinite(x).all())} not finite on the log"'),  # evaluate
    ('tol = _SPAN_TOL * max(1.0, abs(float(t[-1])))',
     'tol = _SPAN_TOL / max(1.0, abs(float(t[-1])))'),  # evaluate
    ('tol = _SPAN_TOL * max(1.0, abs(float(t[-1])))',
     'tol = _SPAN_TOL ** max(1.0, abs(float(t[-1])))'),  # evaluate
    ('tol = _SPAN_TOL * max(1.0, abs(float(t[-1])))',
     'tol = _SPAN_TOL * max( 0.0, abs(float(t[-1])))'),  # evaluate
    ('tol = _SPAN_TOL * max(1.0, abs(float(t[-1])))',
     'tol = _SPAN_TOL * max(1.0, abs(float(t[+1])))'),  # evaluate
    ('if lo < t[0] - tol or hi > t[-1] + tol:  # rtamt would extrapolate the first or last sample',
     'if lo < t[0] % tol or hi > t[-1] + tol:  # rtamt would extrapolate the first or last sample'),  # evaluate
    ('why[name] = f"reads [{lo:g}, {hi:g}] s, the log spans [{t[0]:g}, {t[-1]:g}] s"',
     'why[name] = f"reads [{lo:g}, {hi:g}] s, the log spans [{t[0]:g}, {t[~1]:g}] s"'),  # evaluate
    ('why[name] = f"reads [{lo:g}, {hi:g}] s, the log spans [{t[0]:g}, {t[-1]:g}] s"',
     'why[name] = f"reads [{lo:g}, {hi:g}] s, the log spans [{t[0]:g}, {t[- 0]:g}] s"'),  # evaluate
    ('why[name] = f"cannot be evaluated on this log: {\' \'.join(str(exc).split())[:120]}"',
     'why[name] = f"cannot be evaluated on this log: {\' \'.join(str(exc).split())[: 119]}"'),  # evaluate
]
MUTANTS = [(REQ, old, new, TESTS) for old, new in EDITS]


if __name__ == "__main__":
    raise SystemExit(main(MUTANTS))
