"""The map figures of a run report: shaded relief with the updates, signed error maps, replace vs fuse,
and the change regions a ``fuse`` run detected against the injected changes.

Every map is drawn in the grid's own coordinates, degrees of longitude (x) and latitude (y), straight
from its geo transform (the map is a grid of lat/lon posts), with an aspect that makes a metre look the
same east and north, lat/lon tick labels, a scale bar, the injected terrain changes outlined and the
flight track drawn over it. Colours come from :class:`~terrain_mapping.report.map_layers.MapScales`, which a
scenario fixes: the error maps of a ``replace`` and a ``fuse`` run share one symmetric scale.

``plot_*`` write one PNG and return its path; ``draw_*`` fill a given figure and return it, so a test can
read the norms and artists that were drawn without looking at pixels.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.colors import LightSource, ListedColormap, Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.patheffects import Normal, Stroke
from matplotlib.ticker import Formatter, MaxNLocator
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar  # type: ignore[import-untyped]
from numpy.typing import NDArray
from scipy import ndimage

from terrain_mapping.report.figures import new_figure, save_figure
from terrain_mapping.report.map_layers import ChangeOutline, Extent, GeoView, MapScales, error_limit_m

__all__ = [
    "CHANGE_Z_LIMIT",
    "DegreeFormatter",
    "draw_change_panels",
    "draw_error_panels",
    "error_norm",
    "plot_change_regions",
    "plot_error_maps",
    "plot_rule_comparison",
    "plot_terrain_updates",
]

_MAX_PX = 900  # display cells per side; larger grids are block-reduced first
_TERRAIN = ListedColormap(matplotlib.colormaps["terrain"](np.linspace(0.22, 1.0, 256)))
#: Red = the map is above the truth, blue = below; grey = not observed.
_ERROR_CMAP = matplotlib.colormaps["RdBu_r"].with_extremes(bad="#e6e6e6", over="#67001f", under="#053061")
_HALO = [Stroke(linewidth=3.5, foreground="white"), Normal()]
#: Half-range of the pooled change statistic's colour scale, standard deviations: one scale for every run
#: (the default thresholds, 3 and 4, sit inside it; larger values take the end colours).
CHANGE_Z_LIMIT = 10.0
#: The change regions' fill: lowered (blue), raised (red); posts without a region are left blank.
_REGION_CMAP = ListedColormap(["#2166ac", "#b2182b"]).with_extremes(bad="#ffffff00")
Grids = list[NDArray[Any]]
LatLon = NDArray[np.floating]


def error_norm(limit_m: float) -> Normalize:
    """The symmetric colour norm ``[−limit_m, +limit_m]`` of signed error maps, metres."""
    return Normalize(vmin=-float(limit_m), vmax=float(limit_m))


# -- grids on screen ---------------------------------------------------------------------------------
def _crop(arrays: Sequence[NDArray[Any]], extent: Extent, box: Extent | None) -> tuple[Grids, Extent]:
    """Cut the grids to the cells overlapping ``box`` (same units as ``extent``); arrays and extent."""
    rows, cols = arrays[0].shape
    if box is None:
        return list(arrays), extent
    x0, x1, y0, y1 = extent
    dx, dy = (x1 - x0) / cols, (y1 - y0) / rows
    c0 = int(np.clip(math.floor((box[0] - x0) / dx), 0, cols - 1))
    c1 = int(np.clip(math.ceil((box[1] - x0) / dx), c0 + 1, cols))
    r0 = int(np.clip(math.floor((y1 - box[3]) / dy), 0, rows - 1))
    r1 = int(np.clip(math.ceil((y1 - box[2]) / dy), r0 + 1, rows))
    ext = (x0 + c0 * dx, x0 + c1 * dx, y1 - r1 * dy, y1 - r0 * dy)
    return [a[r0:r1, c0:c1] for a in arrays], ext


def _reduce(arr: NDArray[Any], factor: int, how: str) -> NDArray[Any]:
    """Block-reduce by ``factor`` (trailing partial blocks dropped), ignoring NaN.

    ``how``: ``mean``, ``max``, ``any``, or ``absmax`` (the value of largest magnitude, sign kept, so a
    reduced signed error map still shows its worst cells).
    """
    if factor <= 1:
        return arr
    r, c = (arr.shape[0] // factor) * factor, (arr.shape[1] // factor) * factor
    blocks = arr[:r, :c].reshape(r // factor, factor, c // factor, factor)
    if how == "any":
        return np.asarray(blocks.any(axis=(1, 3)))
    blocks = blocks.astype(np.float64)
    finite = np.isfinite(blocks).any(axis=(1, 3))
    if how == "absmax":
        flat = blocks.transpose(0, 2, 1, 3).reshape(r // factor, c // factor, factor * factor)
        mag = np.where(np.isfinite(flat), np.abs(flat), -1.0)
        pick = np.take_along_axis(flat, mag.argmax(axis=2)[..., None], axis=2)[..., 0]
        return np.where(finite, pick, np.nan)
    filled = np.where(np.isfinite(blocks), blocks, -np.inf if how == "max" else 0.0)
    if how == "max":
        out = filled.max(axis=(1, 3))
    else:
        out = filled.sum(axis=(1, 3)) / np.maximum(np.isfinite(blocks).sum(axis=(1, 3)), 1)
    return np.where(finite, out, np.nan)


def _display(arrays: Sequence[NDArray[Any]], hows: Sequence[str], extent: Extent) -> tuple[Grids, Extent]:
    """Reduce grids larger than ``_MAX_PX`` per side; the extent shrinks with the dropped partial blocks."""
    rows, cols = arrays[0].shape
    f = max(1, math.ceil(max(rows, cols) / _MAX_PX))
    if f == 1:
        return list(arrays), extent
    x0, x1, y0, y1 = extent
    dx, dy = (x1 - x0) / cols, (y1 - y0) / rows
    out = [_reduce(a, f, h) for a, h in zip(arrays, hows, strict=True)]
    nr, nc = out[0].shape
    return out, (x0, x0 + nc * f * dx, y1 - nr * f * dy, y1)


# -- geographic axes ---------------------------------------------------------------------------------
class DegreeFormatter(Formatter):
    """Tick labels such as ``36.25°N`` / ``84.3°W``, with as few decimals as the ticks need."""

    def __init__(self, positive: str, negative: str) -> None:
        self.positive, self.negative = positive, negative
        self.decimals = 3

    def set_locs(self, locs: Sequence[float]) -> None:
        """Pick the decimals once for all the ticks: the fewest that write every tick exactly."""
        values = np.asarray(locs, dtype=np.float64)
        self.decimals = next((d for d in range(7) if np.allclose(values * 10**d, np.round(values * 10**d),
                                                                 atol=1e-6)), 6)

    def __call__(self, x: float, pos: int | None = None) -> str:
        hemi = self.positive if x >= 0 else self.negative
        return f"{abs(x):.{self.decimals}f}°{hemi}"


def _nice_length_m(span_m: float) -> float:
    """A 1, 2 or 5 × 10^k length close to a fifth of ``span_m``."""
    target = max(span_m / 5.0, 1.0)
    base = 10.0 ** math.floor(math.log10(target))
    return float(max((m * base for m in (1.0, 2.0, 5.0) if m * base <= target), default=base))


def _geo_axes(ax: Axes, view: GeoView, ext: Extent, *, ylabel: bool = True, scale_bar: bool = True) -> None:
    """Limits, aspect, lat/lon ticks and a scale bar of a map axes showing ``ext`` (degrees)."""
    ax.set_xlim(ext[0], ext[1])
    ax.set_ylim(ext[2], ext[3])
    ax.set_aspect(view.aspect)
    ax.xaxis.set_major_locator(MaxNLocator(nbins=5, steps=[1, 2, 2.5, 5, 10]))
    ax.yaxis.set_major_locator(MaxNLocator(nbins=5, steps=[1, 2, 2.5, 5, 10]))
    ax.xaxis.set_major_formatter(DegreeFormatter("E", "W"))
    ax.yaxis.set_major_formatter(DegreeFormatter("N", "S"))
    ax.set_xlabel("longitude")
    if ylabel:
        ax.set_ylabel("latitude")
    if scale_bar:
        mx = view.m_per_deg[0]
        length = _nice_length_m((ext[1] - ext[0]) * mx)
        text = f"{length / 1e3:g} km" if length >= 1000 else f"{length:g} m"
        # A bar a few pixels thick: a zero-height bar is not drawn at all.
        thick = 0.006 * (ext[3] - ext[2])
        ax.add_artist(AnchoredSizeBar(ax.transData, length / mx, text, "lower right", pad=0.4, sep=3,
                                      frameon=True, size_vertical=thick, fontproperties={"size": 7}))


def _draw_track(ax: Axes, track_latlon: LatLon | None) -> None:
    """The flight track, in time order: a black line with a white halo, a dot at the start, an arrow."""
    if track_latlon is None:
        return
    f = np.asarray(track_latlon, dtype=np.float64).reshape(-1, 2)
    f = f[np.isfinite(f).all(axis=1)]
    if not len(f):
        return
    lon, lat = f[:, 1], f[:, 0]
    ax.plot(lon, lat, color="black", lw=1.8, zorder=4, label="flight track", path_effects=_HALO)
    ax.plot(lon[:1], lat[:1], "o", color="black", ms=5, zorder=5)
    if len(f) > 1:
        ax.annotate("", xy=(lon[-1], lat[-1]), xytext=(lon[-2], lat[-2]), zorder=5,
                    arrowprops={"arrowstyle": "-|>", "color": "black", "lw": 1.8})


def _draw_changes(ax: Axes, outlines: Sequence[ChangeOutline], *, labels: bool) -> None:
    """Each injected change's outline (dashed) and, with ``labels``, its kind and height.

    Black on a white halo, not a hue: the 256-colour palette of :func:`save_figure` gives a thin line of
    a colour the map does not have to the nearest colour the map does have.
    """
    for i, o in enumerate(outlines):
        ax.plot(o.polygon[:, 1], o.polygon[:, 0], color="black", lw=1.3, ls=(0, (3, 2)), zorder=3,
                path_effects=_HALO, label="injected change" if i == 0 else None)
        if labels:
            _, lat_max, _, lon_max = o.box
            ax.annotate(o.label, (lon_max, lat_max), xytext=(2, 2), textcoords="offset points", fontsize=7,
                        color="black", zorder=6, path_effects=[Stroke(linewidth=2.5, foreground="white"),
                                                               Normal()])


def _outline_points(outlines: Sequence[ChangeOutline]) -> list[LatLon]:
    return [o.polygon for o in outlines]


# -- figures -------------------------------------------------------------------------------------------
def plot_terrain_updates(
    path: str | Path,
    elevation: NDArray[np.floating],
    view: GeoView,
    *,
    updated_latlon: LatLon | None = None,
    track_latlon: LatLon | None = None,
    outlines: Sequence[ChangeOutline] = (),
    elevation_limits_m: tuple[float, float] | None = None,
    crop_margin_m: float | None = 3000.0,
    title: str = "Updated cells along the flight track",
    vert_exag: float = 2.0,
    dpi: int = 120,
) -> Path:
    """Shaded relief of the map with the updated cells (red), the changes and the flight track (Fig. 5).

    Parameters
    ----------
    path : str or Path
        Output PNG (parents created); returned.
    elevation : ndarray, shape (rows, cols), metres MSL
        The map to show (usually the map after the run), on ``view.grid``; NaN = no data.
    view : GeoView
        The map's post grid.
    updated_latlon, track_latlon : ndarray, shape (n, 2), optional
        (lat, lon) degrees of the updated cells, and of the platform per scan in time order.
    outlines : sequence of ChangeOutline
        The injected changes (:func:`~terrain_mapping.report.map_layers.change_outlines`).
    elevation_limits_m : (float, float), optional
        Colour range, metres (``MapScales.elevation_m``); default: the shown cells' range.
    crop_margin_m : float or None
        Show the box around the track, updates and changes plus this margin (metres); None = whole grid.
    title, vert_exag, dpi : str, float, int
        Figure title; vertical exaggeration of the hillshade; PNG resolution.
    """
    elev = np.asarray(elevation, dtype=np.float64)
    box = None
    if crop_margin_m is not None:
        pts = [p for p in (updated_latlon, track_latlon) if p is not None] + _outline_points(outlines)
        box = view.box_around(pts, float(crop_margin_m))
    (elev,), ext = _crop([elev], view.extent, box)
    (elev,), ext = _display([elev], ["mean"], ext)

    finite = np.isfinite(elev)
    if elevation_limits_m is not None:
        lo, hi = elevation_limits_m
    else:
        lo, hi = (float(np.nanmin(elev)), float(np.nanmax(elev))) if finite.any() else (0.0, 1.0)
    hi = hi if hi > lo else lo + 1.0
    mx, my = view.m_per_deg
    dx = (ext[1] - ext[0]) / elev.shape[1] * mx
    dy = (ext[3] - ext[2]) / elev.shape[0] * my
    norm = Normalize(lo, hi, clip=True)
    rgba = LightSource(azdeg=315, altdeg=45).shade(
        np.where(finite, elev, lo), cmap=_TERRAIN, norm=norm, blend_mode="soft", vert_exag=vert_exag,
        dx=dx, dy=dy,
    )
    rgba[~finite, 3] = 0.0

    fig = new_figure(7.0, 6.0)
    ax = fig.add_subplot()
    ax.imshow(rgba, extent=ext, origin="upper", interpolation="nearest")
    fig.colorbar(ScalarMappable(norm, _TERRAIN), ax=ax, shrink=0.8, label="elevation (m MSL)")
    if updated_latlon is not None and len(np.reshape(updated_latlon, (-1, 2))):
        u = np.asarray(updated_latlon, dtype=np.float64).reshape(-1, 2)
        ax.scatter(u[:, 1], u[:, 0], s=3, c="red", edgecolors="none", label=f"updated cells ({len(u)})",
                   zorder=3)
    _draw_changes(ax, outlines, labels=True)
    _draw_track(ax, track_latlon)
    _geo_axes(ax, view, ext)
    ax.set_title(title)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", fontsize=8, framealpha=0.85)
    return save_figure(fig, path, dpi=dpi)


def _rmse(err: NDArray[np.float64]) -> float:
    d = err[np.isfinite(err)]
    return math.sqrt(float(np.mean(d * d))) if d.size else math.nan


def draw_error_panels(
    fig: Figure,
    panels: Sequence[tuple[str, NDArray[np.floating]]],
    *,
    observed: NDArray[np.bool_],
    view: GeoView,
    limit_m: float,
    outlines: Sequence[ChangeOutline] = (),
    track_latlon: LatLon | None = None,
    crop_margin_m: float | None = 1000.0,
    title: str = "",
) -> Figure:
    """Signed error maps ``map − truth``, one panel each, on one symmetric scale; returns ``fig``.

    Parameters
    ----------
    fig : Figure
        An empty figure (:func:`~terrain_mapping.report.figures.new_figure`).
    panels : sequence of (name, error)
        Panel title and signed error ``map − truth`` (metres, shape (rows, cols) on ``view.grid``).
        Cells not ``observed`` are shown grey; each title gets the RMSE over the observed cells.
    observed : ndarray, shape (rows, cols), bool
        Cells holding at least one filtered point.
    view : GeoView
        The map's post grid.
    limit_m : float
        Half-range of the colour scale (``MapScales.error_m``): every panel uses ``[−limit_m, limit_m]``.
    outlines, track_latlon : optional
        The injected changes and the flight track ((lat, lon), shape (m, 2)), drawn on every panel.
    crop_margin_m : float or None
        Show the observed cells and the changes plus this margin (metres); None = whole grid.
    title : str
        Figure title.
    """
    obs = np.asarray(observed, dtype=bool)
    errs = [np.where(obs, np.asarray(e, dtype=np.float64), np.nan) for _, e in panels]
    rmse = [_rmse(e) for e in errs]
    box = None
    if crop_margin_m is not None:
        # The errors and the changes set the box; the track is clipped to it (its start, kilometres
        # before the first observed cell, would only shrink the errors).
        box = view.box_around([view.cells_latlon(obs), *_outline_points(outlines)], float(crop_margin_m))
    arrays, ext = _crop(errs, view.extent, box)
    shown, ext = _display(arrays, ["absmax"] * len(arrays), ext)

    axes = np.atleast_1d(fig.subplots(1, len(panels), sharex=True, sharey=True))
    norm = error_norm(limit_m)
    image = None
    for i, (ax, err, (name, _), e) in enumerate(zip(axes, shown, panels, rmse, strict=True)):
        image = ax.imshow(np.ma.masked_invalid(err), extent=ext, origin="upper", cmap=_ERROR_CMAP, norm=norm,
                          interpolation="nearest")
        _draw_changes(ax, outlines, labels=i == 0)
        _draw_track(ax, track_latlon)
        _geo_axes(ax, view, ext, ylabel=i == 0, scale_bar=i == 0)
        ax.set_title(f"{name}\nRMSE {e:.2f} m" if math.isfinite(e) else name, fontsize=10)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(loc="upper left", fontsize=7, framealpha=0.85)
    if image is not None:
        fig.colorbar(image, ax=list(axes), shrink=0.85, extend="both",
                     label="map − truth (m); red: map too high, grey: not observed")
    if title:
        fig.suptitle(title)
    return fig


def plot_error_maps(
    path: str | Path,
    *,
    preload: NDArray[np.floating],
    final: NDArray[np.floating],
    truth: NDArray[np.floating],
    observed: NDArray[np.bool_],
    view: GeoView,
    limit_m: float | None = None,
    outlines: Sequence[ChangeOutline] = (),
    track_latlon: LatLon | None = None,
    crop_margin_m: float | None = 1000.0,
    title: str = "map − truth over the observed cells",
    dpi: int = 120,
) -> Path:
    """Signed error before and after the run, side by side on one symmetric scale; returns the path.

    ``limit_m`` defaults to :func:`~terrain_mapping.report.map_layers.error_limit_m` of no change (the
    floor); the run report passes the scenario's ``MapScales.error_m``. Other parameters as
    :func:`draw_error_panels`; ``preload``, ``final``, ``truth`` are metres MSL on ``view.grid``.
    """
    pre, fin, tru = (np.asarray(a, dtype=np.float64) for a in (preload, final, truth))
    fig = new_figure(10.0, 5.0)
    draw_error_panels(fig, [("before (preloaded map)", pre - tru), ("after the run", fin - tru)],
                      observed=observed, view=view, limit_m=error_limit_m(()) if limit_m is None else limit_m,
                      outlines=outlines, track_latlon=track_latlon, crop_margin_m=crop_margin_m, title=title)
    return save_figure(fig, path, dpi=dpi)


def plot_rule_comparison(
    path: str | Path,
    *,
    preload: NDArray[np.floating],
    truth: NDArray[np.floating],
    finals: Mapping[str, NDArray[np.floating]],
    observed: NDArray[np.bool_],
    view: GeoView,
    scales: MapScales,
    outlines: Sequence[ChangeOutline] = (),
    track_latlon: LatLon | None = None,
    crop_margin_m: float | None = 1000.0,
    title: str = "map − truth: the update rules side by side",
    dpi: int = 110,
) -> Path:
    """The preload's error and the error after each update rule, one scale (``scales.error_m``).

    Parameters
    ----------
    finals : mapping of str to ndarray
        Map after the run per rule name (e.g. ``{"replace": …, "fuse": …}``), metres MSL, in panel order.
    observed : ndarray, shape (rows, cols), bool
        Cells observed in any of the runs (the union).
    scales : MapScales
        The scenario's scales; only ``error_m`` is used here.

    Other parameters as :func:`draw_error_panels`.
    """
    pre, tru = np.asarray(preload, dtype=np.float64), np.asarray(truth, dtype=np.float64)
    panels = [("before (preloaded map)", pre - tru)]
    panels += [(f"after, update_rule={rule}", np.asarray(f, dtype=np.float64) - tru)
               for rule, f in finals.items()]
    fig = new_figure(4.4 * len(panels) + 0.8, 5.0)
    draw_error_panels(fig, panels, observed=observed, view=view, limit_m=scales.error_m, outlines=outlines,
                      track_latlon=track_latlon, crop_margin_m=crop_margin_m, title=title)
    return save_figure(fig, path, dpi=dpi)


def _region_sign(change_z: NDArray[np.float64], change_region: NDArray[np.float64]) -> NDArray[np.float64]:
    """1 on held posts of a raised region, 0 on a lowered one's, NaN off the regions."""
    held = np.nan_to_num(change_region) > 0.5
    return np.where(held, (change_z > 0).astype(np.float64), np.nan)


def draw_change_panels(
    fig: Figure,
    *,
    change_z: NDArray[np.floating],
    change_region: NDArray[np.floating],
    view: GeoView,
    outlines: Sequence[ChangeOutline] = (),
    track_latlon: LatLon | None = None,
    crop_margin_m: float | None = 500.0,
    zoom_margin_m: float | None = 250.0,
    title: str = "",
) -> Figure:
    """The change regions a ``fuse`` mapper detected, against the injected changes; returns ``fig``.

    Left: the pooled residual against the preload ``change_z`` (standard deviations, red = the radar sees
    the ground above the preload) over every post with evidence, on the fixed scale ``±CHANGE_Z_LIMIT``,
    grey where there is none (``change_z`` exactly 0), the regions hatched. Right, closer in (the
    injected changes and the regions): the regions filled, red for a raised one and blue for a lowered
    one. Both panels outline the injected changes (dashed: the truth's own footprints, as on the error
    maps) and draw the flight track.

    Parameters
    ----------
    change_z, change_region : ndarray, shape (rows, cols) on ``view.grid``
        ``TerrainMapper.change_layers()``: the signed pooled residual, and 1 where a region holds the map.
    view : GeoView
        The map's post grid.
    outlines, track_latlon : optional
        The injected changes and the flight track ((lat, lon), shape (m, 2)).
    crop_margin_m, zoom_margin_m : float or None
        Left: the posts with evidence and the changes plus ``crop_margin_m``; right: the changes and the
        regions plus ``zoom_margin_m`` (metres); None = the whole grid.
    title : str
        Figure title.
    """
    z = np.asarray(change_z, dtype=np.float64)
    region = np.nan_to_num(np.asarray(change_region, dtype=np.float64))
    evidence = np.isfinite(z) & (z != 0.0)
    held = region > 0.5
    n_regions = int(ndimage.label(held, structure=np.ones((3, 3), dtype=bool))[1])
    hatch = {"hatches": ["////"], "colors": "none", "zorder": 3}

    def box(mask: NDArray[np.bool_], margin_m: float | None) -> Extent | None:
        if margin_m is None:
            return None
        return view.box_around([view.cells_latlon(mask), *_outline_points(outlines)], float(margin_m))

    left, right = np.atleast_1d(fig.subplots(1, 2))
    arrays, ext = _crop([np.where(evidence, z, np.nan), held.astype(np.float64)], view.extent,
                        box(evidence | held, crop_margin_m))
    (z_shown, held_shown), ext = _display(arrays, ["absmax", "max"], ext)
    image = left.imshow(np.ma.masked_invalid(z_shown), extent=ext, origin="upper", cmap=_ERROR_CMAP,
                        norm=error_norm(CHANGE_Z_LIMIT), interpolation="nearest")
    handles: list[Any] = []
    if np.nan_to_num(held_shown).any():
        left.contourf(np.nan_to_num(held_shown), levels=[0.5, 1.5], extent=ext, origin="upper", **hatch)
        left.contour(np.nan_to_num(held_shown), levels=[0.5], extent=ext, origin="upper", colors="black",
                     linewidths=0.8, zorder=3)
        handles.append(Patch(facecolor="none", edgecolor="black", hatch="////",
                             label=f"detected region ({n_regions})"))
    _geo_axes(left, view, ext)

    arrays, zoom = _crop([_region_sign(z, region)], view.extent, box(held, zoom_margin_m))
    (sign_shown,), zoom = _display(arrays, ["max"], zoom)
    right.imshow(np.ma.masked_invalid(sign_shown), extent=zoom, origin="upper", cmap=_REGION_CMAP,
                 vmin=0.0, vmax=1.0, interpolation="nearest")
    _geo_axes(right, view, zoom, ylabel=False)
    right.xaxis.set_major_locator(MaxNLocator(nbins=3, steps=[1, 2, 2.5, 5, 10]))  # labels of 3 decimals
    for i, ax in enumerate((left, right)):
        _draw_changes(ax, outlines, labels=i == 1)
        _draw_track(ax, track_latlon)
    left.set_title("pooled residual vs the preload, z (σ)", fontsize=10)
    right.set_title(f"detected change regions: {n_regions} ({int(held.sum())} posts held)", fontsize=10)
    own, _ = left.get_legend_handles_labels()
    left.legend(handles=[*own, *handles], loc="upper left", fontsize=7, framealpha=0.85)
    right.legend(handles=[Patch(color="#b2182b", label="raised region"),
                          Patch(color="#2166ac", label="lowered region")],
                 loc="upper left", fontsize=7, framealpha=0.85)
    fig.colorbar(image, ax=left, shrink=0.85, extend="both",
                 label="z = pooled residual / its σ; grey: no evidence")
    if title:
        fig.suptitle(title)
    return fig


def plot_change_regions(
    path: str | Path,
    *,
    change_z: NDArray[np.floating],
    change_region: NDArray[np.floating],
    view: GeoView,
    outlines: Sequence[ChangeOutline] = (),
    track_latlon: LatLon | None = None,
    crop_margin_m: float | None = 500.0,
    title: str = "detected change regions vs the injected changes",
    dpi: int = 120,
) -> Path:
    """:func:`draw_change_panels` as a PNG; returns the path."""
    fig = new_figure(10.0, 5.0)
    draw_change_panels(fig, change_z=change_z, change_region=change_region, view=view, outlines=outlines,
                       track_latlon=track_latlon, crop_margin_m=crop_margin_m, title=title)
    return save_figure(fig, path, dpi=dpi)
