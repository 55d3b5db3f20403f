"""Geometry of the environment P: validation, predicates, cuts, visibility, geodesics.

See SPEC.md sections 0-5. The entry point is :class:`Environment`. The modules form
layers, each importing only the ones below it (tests/test_import_graph.py): kernels
(``predicates``, ``batch``, ``fan``) and the line-of-sight interface (``sight``); the
frozen core (``core.Boundary``); ``cuts``, ``visibility``, ``shadows``, ``geodesic``;
and ``environment``, the facade that caches what they compute (issue 14).
"""

from proute.geometry.environment import Cut, Environment, Pocket

__all__ = ["Cut", "Environment", "Pocket"]
