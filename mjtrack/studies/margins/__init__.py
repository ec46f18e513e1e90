"""Margins: how far a design is from failing, in each direction a user can change.

A campaign says how often Theorem 1's checks held at sampled points; a falsification finds one
counterexample. A margins search answers what a user tuning gains asks: how far can the model be
wrong, the control be slow or late, the current be strong, before the objective fails? Each
direction goes from its nominal value toward a far one, bracketed level by level, and at every
level the file's ``[vary]`` box is searched for its worst case. The rooms:

- ``spec``: the ``[margins]`` table, its directions and their lattices;
- ``levels``: the bracket along one direction, with no assumption of monotonicity;
- ``search``: every direction and ray at once on the campaign's executors, margins.json, the witnesses;
- ``figures``: the region of a two-direction search.

"held" means no violation found at this budget, not a proof.
"""

from __future__ import annotations

from .search import HELD_MEANS, describe, run
from .spec import Margins, load

__all__ = ["HELD_MEANS", "Margins", "describe", "load", "run"]
