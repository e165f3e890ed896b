"""Float predicates the compiled engine runs as C (rtkdr.compiled).

mypyc has C primitives for ``math.isinf`` and ``math.isnan`` but calls ``math.isfinite`` through the
math module (a Python attribute lookup and call, ~0.3 us): the hot path asks it about 60 times per
step. :func:`isfinite` is the same predicate for a float, built from the two primitives.
"""

from __future__ import annotations

import math


def isfinite(x: float) -> bool:
    """``math.isfinite(x)`` for a float: neither infinite nor nan."""
    return not (math.isinf(x) or math.isnan(x))
