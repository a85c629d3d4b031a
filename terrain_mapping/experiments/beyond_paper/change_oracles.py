"""What the radar's evidence allows on the changed posts: two oracles that know where the terrain changed.

Both take every point a flight put on the map (its nearest post, its residual against the preload
``r = ẑ − P(x̂)`` and that residual's variance ``q``, as the ``fuse`` rule models them:
:attr:`terrain_mapping.core.change_regions.ChangeRegions.point_log`) and the true changed posts, which no
rule in flight knows:

- **per post**: each changed post set to the preload plus the inverse-variance mean of the residuals of
  all the points on it (``Σ r/q / Σ 1/q``): the best any rule that looks at one post at a time can do;
- **per footprint**: each connected footprint of changed posts gets one weighted least-squares quadratic
  surface ``r(u, v) = a + b u + c v + d u² + e uv + f v²`` (``u, v`` the post offsets from the footprint's
  centre) fitted to all of its points (a plane below 10 points, a constant below 4), evaluated at its
  posts: what pooling can reach when the region is known exactly.

A changed post without a point keeps its preload in both.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

__all__ = ["PointLog", "footprint_oracle", "per_post_oracle"]

#: One ``ChangeRegions.add`` call's points: nearest post (flat index), residual (m), its variance (m²).
PointLog = Sequence[tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]]


def _points(log: PointLog) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    if not log:
        return np.empty(0, dtype=np.int64), np.empty(0), np.empty(0)
    return (np.concatenate([p[0] for p in log]), np.concatenate([p[1] for p in log]),
            np.concatenate([p[2] for p in log]))


def per_post_oracle(log: PointLog, preload: NDArray[np.floating], changed: NDArray[np.bool_]
                    ) -> NDArray[np.float64]:
    """The map the per-post oracle makes, shape of ``preload`` (metres MSL).

    Parameters
    ----------
    log : the flight's points (see the module docstring).
    preload : ndarray, shape (rows, cols)
        The preloaded map.
    changed : ndarray of bool, shape (rows, cols)
        The posts the truth changed.
    """
    lin, r, q = _points(log)
    out = np.array(preload, dtype=np.float64)
    on = changed.reshape(-1)[lin]
    lin, r, q = lin[on], r[on], q[on]
    if lin.size:
        cells, inv = np.unique(lin, return_inverse=True)
        w = np.bincount(inv, weights=1.0 / q)
        s = np.bincount(inv, weights=r / q)
        flat = out.reshape(-1)
        flat[cells] += s / w
    return out


def footprint_oracle(log: PointLog, preload: NDArray[np.floating], changed: NDArray[np.bool_]
                     ) -> NDArray[np.float64]:
    """The map the footprint oracle makes, shape of ``preload`` (metres MSL); arguments as
    :func:`per_post_oracle`. Footprints are the 8-connected components of ``changed``."""
    lin, r, q = _points(log)
    out = np.array(preload, dtype=np.float64)
    labels, n = ndimage.label(changed, structure=np.ones((3, 3), dtype=bool))
    cols = changed.shape[1]
    point_label = labels.reshape(-1)[lin]
    for lab in range(1, n + 1):
        mine = point_label == lab
        if not mine.any():
            continue
        pr, pc = np.divmod(lin[mine], cols)
        posts_r, posts_c = np.nonzero(labels == lab)
        r0, c0 = posts_r.mean(), posts_c.mean()
        design = _design(pr - r0, pc - c0, int(mine.sum()))
        w = np.sqrt(1.0 / q[mine])
        coef, *_ = np.linalg.lstsq(design * w[:, None], r[mine] * w, rcond=None)
        at = _design(posts_r - r0, posts_c - c0, int(mine.sum()))
        out[posts_r, posts_c] += at @ coef
    return out


def _design(u: NDArray[np.floating], v: NDArray[np.floating], n_points: int) -> NDArray[np.float64]:
    """The surface's terms at ``(u, v)``: quadratic from 10 points, a plane from 4, else a constant."""
    one = np.ones(np.shape(u))
    if n_points >= 10:
        return np.column_stack([one, u, v, u * u, u * v, v * v]).astype(np.float64)
    if n_points >= 4:
        return np.column_stack([one, u, v]).astype(np.float64)
    return one[:, None].astype(np.float64)
