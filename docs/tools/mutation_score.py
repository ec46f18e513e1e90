"""The mutation score of the verdict's and the tallies' modules, with cosmic-ray: run on demand, not in CI.

    pip install cosmic-ray
    python docs/tools/mutation_score.py levels           # one module (see MODULES)
    python docs/tools/mutation_score.py levels report    # several; "all" for every one

Each module is mutated by every cosmic-ray operator, one mutant at a time, and the tests that cover it are run
on each (``MODULES``): a mutant is killed when they fail. It prints each module's score and its survivors
(``cr-report --show-pending``) and keeps the session (``--keep DIR``) for ``cr-html``. docs/mutation.md
publishes the score and explains every survivor.

Why cosmic-ray and not mutmut: mutmut 3 rewrites each function of a module into a trampoline that picks the
mutant at run time, and it leaves decorated functions out. The functions that fold Theorem 1's verdict
(``theorem1.py``'s ``@njit`` folds, ``loop.py``'s compiled template) are decorated, and numba could not compile
a trampoline anyway. cosmic-ray edits one source file, runs a command and restores the file, as
``docs/tools/mutate.py`` does: the compiled modules take their mutants like any other (each compiles cold).
cosmic-ray edits the files in place, so this runs it in a copy of the checkout, never in the checkout itself: a
run of mjtrack started meanwhile would import the mutant.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PYTEST = "python -m pytest -q -x -p no:cacheprovider"
#: name -> (the module, the tests that cover it, the cosmic-ray timeout per mutant in seconds).
MODULES = {
    "levels": ("mjtrack/margins/levels.py",
               "tests/test_tallies.py tests/test_statuses.py tests/test_margins.py -m 'not physics'", 120),
    "statuses": ("mjtrack/statuses.py", "tests/test_tallies.py tests/test_statuses.py", 120),
    "report": ("mjtrack/campaign/report.py", "tests/test_tallies.py tests/test_statuses.py tests/test_campaign.py "
               "-m 'not physics'", 300),
    "search": ("mjtrack/falsify/search.py", "tests/test_tallies.py tests/test_falsify.py -m 'not physics'", 300),
    "margins": ("mjtrack/margins/search.py", "tests/test_tallies.py tests/test_margins.py -m 'not physics'", 300),
    "requirements": ("mjtrack/requirements.py", "tests/test_verdict_oracle.py tests/test_falsify.py "
                     "-k 'stl or requirement or formula'", 600),
    "theorem1": ("mjtrack/theorem1.py", "tests/test_theorem1.py tests/test_verdict_oracle.py", 900),
}

CONFIG = """[cosmic-ray]
module-path = "{module}"
timeout = {timeout}
excluded-modules = []
test-command = "{command}"

[cosmic-ray.distributor]
name = "local"
"""


def score(name: str, keep: Path | None) -> None:
    module, tests, timeout = MODULES[name]
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / "mjtrack-mutation"
        shutil.copytree(ROOT, copy, ignore=shutil.ignore_patterns(".git", "runs", "__pycache__", "*.egg-info",
                                                                   ".hypothesis", ".benchmarks"))
        env = {**os.environ, "PYTHONPATH": str(copy)}  # the copy's mjtrack, not the installed checkout's
        config, session = copy / "cosmic-ray.toml", copy / f"{name}.sqlite"
        config.write_text(CONFIG.format(module=module, timeout=float(timeout),
                                        command=f"{PYTEST} {tests}".replace('"', '\\"')))

        def cr(*args: str) -> str:
            r = subprocess.run(list(args), cwd=copy, env=env, capture_output=True, text=True)
            if r.returncode != 0:
                raise SystemExit(f"{' '.join(args)} failed:\n{r.stdout}\n{r.stderr}")
            return r.stdout

        cr("cosmic-ray", "init", str(config), str(session))
        cr("cosmic-ray", "baseline", str(config))  # the tests pass on the unmutated copy, or nothing is measured
        cr("cosmic-ray", "exec", str(config), str(session))
        print(f"== {name}: {module}\n{cr('cr-report', '--show-pending', str(session))}", flush=True)
        if keep is not None:
            keep.mkdir(parents=True, exist_ok=True)
            shutil.copy(session, keep / session.name)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("modules", nargs="+", choices=[*MODULES, "all"])
    ap.add_argument("--keep", type=Path, help="copy each session's database here (for cr-html, cr-report)")
    args = ap.parse_args()
    if shutil.which("cosmic-ray") is None:
        print("cosmic-ray is not installed: pip install cosmic-ray", file=sys.stderr)
        return 2
    for name in (MODULES if "all" in args.modules else args.modules):
        score(name, args.keep)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
