"""Comparing two-objective Pareto fronts across seeds: coverage and normalised hypervolume.

Pure functions of objective arrays (rows = points, columns = objectives, all minimised).

* :func:`coverage` is Zitzler's C(A, B): the share of B's points weakly dominated by (no worse in
  every objective than) some point of A. It is not symmetric; report C(A, B) and C(B, A) both.
* :func:`normalised_hypervolume`: objectives are mapped to [0, 1] by a common ideal and nadir (the
  componentwise min and max of the *union* of every front compared), and the hypervolume is taken
  against a reference point just beyond that nadir (``1 + margin`` in every objective), so the number
  measures the fronts' difference instead of the size of an arbitrary box.
"""

from __future__ import annotations

import numpy as np

__all__ = ["coverage", "strict_dominated_share", "bounds_of", "normalised_hypervolume", "hypervolume_2d"]


def coverage(a: np.ndarray, b: np.ndarray) -> float:
    """C(a, b): share of ``b``'s points weakly dominated by some point of ``a`` (NaN if b is empty)."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    if b.size == 0:
        return float("nan")
    if a.size == 0:
        return 0.0
    return float(np.mean([np.all(a <= q, axis=1).any() for q in b]))


def strict_dominated_share(a: np.ndarray, b: np.ndarray) -> float:
    """Share of ``b``'s points Pareto-dominated (<= everywhere, < somewhere) by a point of ``a``."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    if b.size == 0:
        return float("nan")
    if a.size == 0:
        return 0.0
    return float(np.mean([(np.all(a <= q, axis=1) & np.any(a < q, axis=1)).any() for q in b]))


def bounds_of(*fronts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ideal (componentwise min) and nadir (max) of the union of ``fronts``; NaN when they hold no
    point (every run of a search failed: nothing to normalise by)."""
    points = [np.atleast_2d(f) for f in fronts if np.size(f)]
    if not points:
        width = max((np.shape(f)[-1] for f in fronts if np.ndim(f) == 2), default=2)
        return np.full(width, np.nan), np.full(width, np.nan)
    union = np.vstack(points)
    return union.min(axis=0), union.max(axis=0)


def hypervolume_2d(F: np.ndarray, ref: np.ndarray) -> float:
    """Exact area dominated by the two-objective set ``F`` and bounded by ``ref`` (a sweep)."""
    F = np.atleast_2d(F)
    F = F[np.all(F < ref, axis=1)] if F.size else F
    if F.size == 0:
        return 0.0
    F = F[np.lexsort((F[:, 1], F[:, 0]))]
    area, best2 = 0.0, ref[1]
    for f1, f2 in F:  # by f1 ascending: each improvement in f2 adds the strip [f1, ref1] x [f2, best f2 so far]
        if f2 < best2:
            area += (ref[0] - f1) * (best2 - f2)
            best2 = f2
    return float(area)


def normalised_hypervolume(F: np.ndarray, ideal: np.ndarray, nadir: np.ndarray, margin: float = 0.05) -> float:
    """Hypervolume of ``F`` in objectives scaled by (ideal, nadir), reference point ``1 + margin``."""
    span = np.where(nadir > ideal, nadir - ideal, 1.0)
    G = (np.atleast_2d(F) - ideal) / span
    return hypervolume_2d(G, np.full(G.shape[1], 1.0 + margin))
