"""Falsification: search for the worst case of a requirement instead of sampling the typical one.

A campaign samples; a falsification searches. Each trial asks an optimizer (``optimizers``) for
points of ``[vary]``'s box (``space``), runs them as campaign samples on the campaign's executors
(local processes or Dask), and minimises the objective's robustness, Theorem 1's margins or an STL
requirement's (``mjtrack.verdict.requirements``), until a run violates it or the budget is spent. The
rooms:

- ``spec``: the ``[falsify]`` table and its checks;
- ``space``: the box as the unit cube;
- ``optimizers``: CMA-ES (``cma``), TPE (optuna) and uniform random, one ask/tell interface;
- ``search``: the trials, evaluations.csv, falsify.json and the witnesses;
- ``figures``: best robustness against simulations, and the worst witness.
"""

from __future__ import annotations

from .search import describe, run
from .spec import Falsification, load

__all__ = ["Falsification", "describe", "load", "run"]
