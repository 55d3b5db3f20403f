"""Geometry of the environment P: validation, predicates, cuts, visibility, geodesics.

See SPEC.md sections 0-5. The entry point is :class:`Environment`.
"""

from proute.geometry.environment import Cut, Environment, Pocket

__all__ = ["Cut", "Environment", "Pocket"]
