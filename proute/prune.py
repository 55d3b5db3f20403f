"""Algorithm 2: prune the RRT to the subtree that joins the protected vertices.

SPEC.md section 8: repeatedly delete leaves that are not coverage points (nor
representative points, which SPEC.md section 6 also protects). O(|V|).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from proute.route import Route

__all__ = ["prune"]


def prune(route: Route) -> Route:
    """Delete unprotected leaves until none is left (Algorithm 2).

    Parameters
    ----------
    route
        A tree; its coverage and representative points are protected.

    Returns
    -------
    Route
        The pruned tree, vertices renumbered in their original order. Every leaf of the
        result is protected. A tree whose protected set is empty is returned unchanged.
    """
    protected = route.protected
    n = route.n_vertices
    if not protected or n <= 1:
        return route
    degree = route.degrees.copy()
    adjacency: list[list[int]] = [[] for _ in range(n)]
    for a, b in route.edges.tolist():
        adjacency[a].append(b)
        adjacency[b].append(a)
    alive = np.ones(n, dtype=bool)
    queue = deque(i for i in range(n) if degree[i] <= 1 and i not in protected)
    while queue:
        i = queue.popleft()
        if not alive[i] or i in protected or degree[i] > 1:
            continue
        if alive.sum() <= 1:
            break
        alive[i] = False
        for j in adjacency[i]:
            if alive[j]:
                degree[j] -= 1
                if degree[j] <= 1 and j not in protected:
                    queue.append(j)
    return route.relabel(np.nonzero(alive)[0])
