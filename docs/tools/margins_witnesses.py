"""Rerun every witness and every held scenario that margins searches wrote, and check each says what it claims.

    python docs/tools/margins_witnesses.py runs/margins/*        # the directories of mjtrack margins

A witness (``witnesses/NAME-broken.toml``) must rerun to a violation of its path's objective
(robustness < 0); a held scenario (``witnesses/NAME-held.toml``) must rerun ok with the objective
kept (robustness >= 0). Each file is an ordinary scenario, rerun by ``mjtrack run FILE --out DIR``.
Prints one line per directory and the totals; exits 1 if any file fails its claim.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))


def robustness(summary: dict, objective: str) -> float | None:
    if objective.startswith("theorem1."):
        return summary["theorem1"][objective.split(".", 1)[1]]["robustness"]
    return summary["requirements"].get(objective)


def check(directory: Path, tmp: Path) -> tuple[int, int, list[str]]:
    from mjtrack.cli import main

    rec = json.loads((directory / "margins.json").read_text())
    good = total = 0
    bad = []
    for entry in [*rec["directions"], *rec["rays"]]:
        for what, claim in (("witness", "broken"), ("held_scenario", "held")):
            if entry[what] is None:
                continue
            total += 1
            out = tmp / f"{directory.name}-{Path(entry[what]).stem}"
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
                code = main(["run", str(directory / entry[what]), "--out", str(out), "--no-figures", "--quiet"])
            summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").is_file() else {}
            r = robustness(summary, entry["objective"]) if summary else None
            ok = (r is not None and r < 0) if claim == "broken" else (
                code == 0 and summary.get("status") == "ok" and r is not None and r >= 0)
            good += ok
            if not ok:
                bad.append(f"{directory.name}/{entry[what]}: claims {claim}, reran to robustness {r} "
                           f"({summary.get('status')})")
    return good, total, bad


def main(argv: list[str]) -> int:
    good = total = 0
    failures = []
    with tempfile.TemporaryDirectory() as tmp:
        for d in map(Path, argv):
            g, t, bad = check(d, Path(tmp))
            good, total, failures = good + g, total + t, failures + bad
            print(f"{d.name}: {g} of {t} rerun as claimed", flush=True)
    for line in failures:
        print(line)
    print(f"total: {good} of {total} witnesses and held scenarios rerun as claimed")
    return 0 if good == total else 1


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
