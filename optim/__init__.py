"""CasADi refinement of p-routes (SPEC.md section 9; issue 4).

:func:`refine` lowers v' of a plan's route by a trust-region method with convex inner
problems over safe corridors (:mod:`optim.corridor`). This package imports ``proute``;
``proute`` never imports it.
"""

from optim.corridor import Corridor, CorridorBuilder
from optim.refine import RefineOptions, refine

__all__ = ["Corridor", "CorridorBuilder", "RefineOptions", "refine"]
