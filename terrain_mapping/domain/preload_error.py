"""The preloaded map's error: a spatially correlated Gaussian field (DESIGN §5, ``terrain.preload_error``).

A real DTED tile is not exact where nothing changed: its heights carry an error that is smooth over
hundreds of metres (the survey's and the interpolation's), not independent post by post. A scenario may
add such an error to the preloaded map only, never to the truth, so the mapper starts from a map that is
wrong everywhere by a little and not only at the changes. The field is made once per map from its post
grid and a seed; the scenario (:mod:`radar_sim.scenario_terrain`) and the mapper node both call
:func:`preload_posts`, so the two build the same preload, value for value.

ROS-free; numpy and scipy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.fft
from numpy.typing import NDArray

from terrain_mapping.domain.dem import DemRaster
from terrain_mapping.domain.errors import ConfigError
from terrain_mapping.domain.post_grid import MAX_POSTS, PostGrid, resample_to_posts

__all__ = ["PreloadError", "add_preload_error", "correlated_error_field", "preload_posts"]

#: Padding of the FFT grid past the map, in correlation lengths: the FFT's filter is circular, so without
#: it the map's north edge would be correlated with its south edge. At 5 L apart the correlation is
#: exp(-12.5) = 4e-6.
_PAD_CORRELATIONS = 5.0
#: Mixed into the seed so that the field's white noise is its own stream: the radar draws scan k from
#: default_rng([seed, k]) and the GMM from default_rng([seed, K]), and a preload error of seed 0 must not
#: reuse the noise of scan 0 of a run of seed 0. (The bytes of "preload"; no scan id reaches it.)
_STREAM = 0x7072656C6F6164


@dataclass(frozen=True)
class PreloadError:
    """A scenario's ``terrain.preload_error``: see :func:`correlated_error_field` for the meaning."""

    #: Marginal standard deviation of the error at each post, metres (> 0; 0 is "off" and is represented
    #: by no PreloadError at all).
    sigma_m: float
    #: Correlation length L, metres: corr(d) = exp(-d² / (2 L²)).
    correlation_m: float
    #: Seed of the field (>= 0).
    seed: int = 0

    def field(self, grid: PostGrid) -> NDArray[np.float32]:
        """The error field on ``grid``'s posts, shape (rows, cols), float32 metres."""
        return correlated_error_field(
            grid.shape, spacing_m=grid.spacing_m, sigma_m=self.sigma_m, correlation_m=self.correlation_m,
            seed=self.seed,
        )


def correlated_error_field(
    shape: tuple[int, int],
    *,
    spacing_m: tuple[float, float],
    sigma_m: float,
    correlation_m: float,
    seed: int,
) -> NDArray[np.float32]:
    """A zero-mean, stationary Gaussian random field on a grid of posts, with a Gaussian correlation.

    The field e has, at every post, E[e] = 0 and std(e) = ``sigma_m``, and between two posts a distance d
    apart (in metres, on the grid's axes: d² = (Δrow·dy)² + (Δcol·dx)²) the correlation

        corr(d) = exp(-d² / (2 L²)),  L = ``correlation_m``,

    so corr(L) = e^-1/2 ≈ 0.61, corr(2 L) ≈ 0.14 and corr(3 L) ≈ 0.011. (L is the standard deviation of
    the correlation function read as a Gaussian; not the 1/e distance, which is √2 L.)

    How: white noise N(0, 1) on the posts, filtered by a Gaussian kernel of standard deviation L / √2
    (a Gaussian filter of std s turns white noise into a field of covariance ∝ exp(-d² / (4 s²))), by
    FFT, so that the cost does not grow with L: about 0.7 s for 4000 x 4000 posts, 40 ms for the demo's
    1000 x 1200 (most of it drawing the noise). The noise is drawn on a grid padded by 5 L (at most the
    map's own size) past the south and east edges and cropped, so the circular FFT filter does not tie
    opposite edges together.

    The scale is analytic, not measured on the realisation: by Parseval, the filtered unit noise has
    variance (1/N) Σ |H(f)|² over the padded grid's N frequencies, and the field is divided by its root,
    so the marginal std is ``sigma_m`` exactly at every post (as a random variable). One realisation's
    empirical std over the map differs from it by roughly L / (map extent) (fewer independent patches);
    its empirical mean is not removed either, for the same reason: the field is one draw of the stated
    process, not a field forced to the stated moments.

    On the lattice, the stated correlation holds to 1e-5 when L >= 1.5 post spacings along each axis
    (3e-3 at one spacing); for a shorter L the field tends to white noise of std ``sigma_m`` (its
    spectrum is cut at the posts' Nyquist frequency). With the pad capped at the map's size, an L longer
    than a fifth of the map leaves some correlation between opposite edges.

    Parameters
    ----------
    shape : (rows, cols)
        The grid's shape, posts (each >= 1).
    spacing_m : (dy, dx)
        Post spacing along rows (north-south) and columns (east-west), metres (> 0): a map in degrees
        has dx = dy cos(latitude); :attr:`PostGrid.spacing_m` gives them at the map's origin.
    sigma_m : float
        Marginal standard deviation, metres (>= 0; 0 gives zeros).
    correlation_m : float
        Correlation length L, metres (> 0), as above.
    seed : int
        Seed (>= 0): the same arguments give the same field, bit for bit.

    Returns
    -------
    ndarray of float32, shape ``shape``, metres.

    Raises
    ------
    ConfigError
        A shape, spacing, sigma, correlation length or seed outside the allowed values.
    """
    rows, cols = (int(n) for n in shape)
    dy, dx = (float(s) for s in spacing_m)
    if rows < 1 or cols < 1:
        raise ConfigError(f"correlated_error_field: shape {shape} must be at least 1 x 1 posts")
    if not (dy > 0 and dx > 0 and math.isfinite(dy + dx)):
        raise ConfigError(f"correlated_error_field: spacing_m = {spacing_m} must be positive metres")
    if not (sigma_m >= 0 and math.isfinite(sigma_m)):
        raise ConfigError(f"correlated_error_field: sigma_m = {sigma_m!r} must be a number >= 0")
    if not (correlation_m > 0 and math.isfinite(correlation_m)):
        raise ConfigError(f"correlated_error_field: correlation_m = {correlation_m!r} must be a number > 0")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"correlated_error_field: seed = {seed!r} must be a whole number >= 0")
    if sigma_m == 0:
        return np.zeros((rows, cols), dtype=np.float32)
    # The padded FFT grid, each axis to a fast length (the pad is what breaks the circular wrap-around).
    pad_y = min(math.ceil(_PAD_CORRELATIONS * correlation_m / dy), rows)
    pad_x = min(math.ceil(_PAD_CORRELATIONS * correlation_m / dx), cols)
    ny = scipy.fft.next_fast_len(rows + pad_y, real=True)
    nx = scipy.fft.next_fast_len(cols + pad_x, real=True)
    # Transfer function of the Gaussian kernel of std s = L/√2 metres, per axis (the kernel is separable):
    # H(f) = exp(-2 π² s² f²), f in cycles per metre. Its square exp(-4 π² s² f²) = exp(-2 π² L² f²) is
    # the spectrum of exp(-d²/(2 L²)): that is what makes the stated correlation.
    a = 2.0 * math.pi**2 * (0.5 * correlation_m * correlation_m)
    hy = np.exp(-a * scipy.fft.fftfreq(ny, d=dy) ** 2)
    hx = np.exp(-a * scipy.fft.rfftfreq(nx, d=dx) ** 2)  # the half spectrum rfft2 keeps along columns
    # Parseval: the variance of the filtered unit white noise is the mean of |H|² over all N frequencies,
    # and it factorises over the two axes (the x axis over its full spectrum, not rfft's half). Dividing
    # by its root makes the marginal std exactly sigma_m.
    var_y = float(np.mean(hy * hy))
    var_x = float(np.mean(np.exp(-2.0 * a * scipy.fft.fftfreq(nx, d=dx) ** 2)))
    scale = sigma_m / math.sqrt(var_y * var_x)
    rng = np.random.default_rng([int(seed), _STREAM])
    # float32 noise and transforms: half the memory and time of float64, and 1e-7 relative error is far
    # below any height error worth simulating.
    noise = rng.standard_normal((ny, nx), dtype=np.float32)
    spectrum = scipy.fft.rfft2(noise)
    spectrum *= (hy * scale).astype(np.float32)[:, None]
    spectrum *= hx.astype(np.float32)[None, :]
    field = scipy.fft.irfft2(spectrum, s=(ny, nx))
    return np.ascontiguousarray(field[:rows, :cols], dtype=np.float32)


def add_preload_error(
    preload: NDArray[np.float32], grid: PostGrid, error: PreloadError | None
) -> NDArray[np.float32]:
    """``preload`` plus ``error``'s field on ``grid`` (a new array); ``preload`` itself when ``error`` is
    None, so a scenario without ``terrain.preload_error`` keeps its preload bit for bit.

    A NaN post (no data) stays NaN: NaN + e is NaN, and the error never invents a height.
    """
    if error is None:
        return preload
    if preload.shape != grid.shape:
        raise ConfigError(f"add_preload_error: a preload of shape {preload.shape} on a grid of {grid.shape}")
    return np.add(preload, error.field(grid), dtype=np.float32)


def preload_posts(
    dem: DemRaster,
    *,
    spacing_arcsec: float = 1.0,
    max_posts: int = MAX_POSTS,
    error: PreloadError | None = None,
) -> tuple[PostGrid, NDArray[np.float32]]:
    """The preloaded map of a source: ``dem`` resampled onto posts (:func:`resample_to_posts`), plus
    ``error``'s field (none by default).

    The one way the preload is built, by the scenario and by the mapper node alike, so that a graph run
    (whose mapper node reads ``map.*``) and the pure loop start from the same map.

    Raises
    ------
    DemError
        From :func:`resample_to_posts` (too many posts, too small a map, no valid post).
    """
    grid, heights = resample_to_posts(dem, spacing_arcsec=spacing_arcsec, max_posts=max_posts)
    return grid, add_preload_error(heights, grid, error)
