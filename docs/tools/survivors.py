"""The survivors of a mutation measurement that are not equivalent, each applied alone: does a test kill it now?

    python docs/tools/survivors.py requirements          # or folds, loop; no argument: all

``python docs/tools/mutation_score.py NAME`` measured these modules before the tests that kill these mutants were
written (docs/mutation.md lists each measurement's equivalent survivors, with why). Each survivor is cosmic-ray's
own edit, as text, applied to a copy of the checkout (``mutate.main``), and the module's test selection in
``MODULES`` (which now holds the new tests) is run on it.
"""

from __future__ import annotations

import shlex
import sys

from mutate import main
from mutation_score import MODULES

#: name in MODULES -> the edits (old text, new text) that survived its measurement and are not equivalent
SURVIVORS = {
    "requirements": [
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
    ],
    "folds": [
        ('margin = (bound - value) / bound if bound > 0.0 else (0.0 if value <= 0.0 else -math.inf)',
         'margin = (bound - value) / bound if bound > 0.0 else (0.0 if value < 0.0 else -math.inf)'),  # _fold
        ('return (margin + slack) / w if 0.0 < w < 1.0 else margin + slack',
         'return (margin + slack) / w if -1.0 < w < 1.0 else margin + slack'),  # robustness_term
        ('printed = b[V3_0] * decay + b[V_INF]  # (15) as printed',
         'printed = b[V3_0] + decay + b[V_INF]  # (15) as printed'),  # decay_update
        ('printed = b[V3_0] * decay + b[V_INF]  # (15) as printed',
         'printed = b[V3_0] - decay + b[V_INF]  # (15) as printed'),  # decay_update
        ('b[PRINTED_MARGIN] = min(b[PRINTED_MARGIN], (printed - v3) / printed if printed > 0.0 else 0.0)',
         'b[PRINTED_MARGIN] = min(b[PRINTED_MARGIN], (printed * v3) / printed if printed > 0.0 else 0.0)'),  # decay_update
        ('b[PRINTED_MARGIN] = min(b[PRINTED_MARGIN], (printed - v3) / printed if printed > 0.0 else 0.0)',
         'b[PRINTED_MARGIN] = min(b[PRINTED_MARGIN], (printed - v3) / printed if printed > 1.0 else 0.0)'),  # decay_update
        ('if v3 > b[V_INF] and excess0 > 0.0:',
         'if v3 > b[V_INF] and excess0 > -1.0:'),  # decay_update
    ],
    "loop": [  # the blow-up's record, V3(0), the largest error, the error folded under noise
        ('if k == 0:',
         'if not k == 0:'),  # advance
        ('if math.isnan(s[BLOW_T]) and v3 > cfgf[BLOWUP_FACTOR] * max(s[V3_0], 1e-12):',
         'if math.isnan(s[BLOW_T]) and v3 > cfgf[BLOWUP_FACTOR] + max(s[V3_0], 1e-12):'),  # advance
        ('if math.isnan(s[BLOW_T]) and v3 > cfgf[BLOWUP_FACTOR] * max(s[V3_0], 1e-12):',
         'if math.isnan(s[BLOW_T]) and v3 > cfgf[BLOWUP_FACTOR] ** max(s[V3_0], 1e-12):'),  # advance
        ('if math.isnan(s[BLOW_T]) and v3 > cfgf[BLOWUP_FACTOR] * max(s[V3_0], 1e-12):',
         'if math.isnan(s[BLOW_T]) or v3 > cfgf[BLOWUP_FACTOR] * max(s[V3_0], 1e-12):'),  # advance
        ('saturated = saturated or cmd[i] <= lo[i] or cmd[i] >= hi[i]',
         'saturated = saturated or cmd[i] < lo[i] or cmd[i] >= hi[i]'),  # advance
        ('saturated = saturated or cmd[i] <= lo[i] or cmd[i] >= hi[i]',
         'saturated = saturated or cmd[i] <= lo[i] or cmd[i] <= hi[i]'),  # advance
        ('s[BLOW_RANK] = info[rank_at] / s[RANK0] if s[RANK0] > 0 else math.nan',
         's[BLOW_RANK] = info[rank_at] / s[RANK0] if s[RANK0] < 0 else math.nan'),  # advance
        ('s[BLOW_RANK] = info[rank_at] / s[RANK0] if s[RANK0] > 0 else math.nan',
         's[BLOW_RANK] = info[rank_at] % s[RANK0] if s[RANK0] > 0 else math.nan'),  # advance
        ('s[BLOW_SAT] = 1.0 if saturated else 0.0',
         's[BLOW_SAT] = 1.0 if saturated else 1.0'),  # advance
        ('elif v3 > s[V3_PEAK]:',
         'elif v3 == s[V3_PEAK]:'),  # advance
        ('if si[STATUS] != WARNED and err > s[MAX_ERR]:',
         'if si[STATUS] != WARNED and err == s[MAX_ERR]:'),  # advance (measured as `if err > s[MAX_ERR]:`, before pass 15)
        ("if cfg[NOISE] != 0:  # info's error is the measured one",
         "if cfg[NOISE] != 1:  # info's error is the measured one"),  # advance
    ],
}


def mutants(name: str) -> list[tuple[str, str, str, list[str]]]:
    module, tests = MODULES[name][:2]
    return [(module, old, new, shlex.split(tests)) for old, new in SURVIVORS[name]]


if __name__ == "__main__":
    names = sys.argv[1:] or list(SURVIVORS)
    raise SystemExit(main([m for name in names for m in mutants(name)]))
