"""The change oracles (terrain_mapping/experiments/beyond_paper/change_oracles.py) on points whose answer is
known."""

from __future__ import annotations

import numpy as np

from terrain_mapping.experiments.beyond_paper.change_oracles import footprint_oracle, per_post_oracle


def _log(posts: np.ndarray, residual: np.ndarray, q: np.ndarray):
    return [(posts.astype(np.int64), residual.astype(np.float64), q.astype(np.float64))]


def test_the_per_post_oracle_is_the_inverse_variance_mean_of_each_changed_posts_points() -> None:
    preload = np.full((4, 4), 100.0)
    changed = np.zeros((4, 4), dtype=bool)
    changed[1, 1] = changed[2, 2] = True
    # Post (1, 1) = 5: residuals 10 (q 1) and 20 (q 4) -> (10 + 5) / (1 + 0.25) = 12; post (0, 0) is
    # unchanged and keeps its preload whatever its points say; (2, 2) has no point.
    log = _log(np.array([5, 5, 0]), np.array([10.0, 20.0, 50.0]), np.array([1.0, 4.0, 1.0]))
    out = per_post_oracle(log, preload, changed)
    assert out[1, 1] == 112.0 and out[0, 0] == 100.0 and out[2, 2] == 100.0


def test_the_footprint_oracle_recovers_a_quadratic_change_from_noisy_points() -> None:
    rng = np.random.default_rng(0)
    shape = (30, 30)
    rr, cc = np.mgrid[0:30, 0:30]
    surface = 20.0 - 0.3 * (rr - 15.0) ** 2 - 0.2 * (cc - 14.0) ** 2
    changed = surface > 1.0
    preload = np.zeros(shape)
    posts = rng.choice(np.flatnonzero(changed), 400)
    noise = rng.standard_normal(posts.size) * 3.0
    out = footprint_oracle(_log(posts, surface.reshape(-1)[posts] + noise, np.full(posts.size, 9.0)),
                           preload, changed)
    err = (out - surface)[changed]
    assert np.sqrt(np.mean(err**2)) < 0.6  # 400 points of 3 m on ~80 posts: well under a point's error
    assert (out[~changed] == 0.0).all()
    # A footprint with fewer than 4 points gets one offset: their inverse-variance mean.
    few = footprint_oracle(_log(posts[:2], np.array([6.0, 10.0]), np.array([1.0, 1.0])), preload, changed)
    assert np.allclose(few[changed], 8.0)
