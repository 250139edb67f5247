"""Clutteredness xi of a table layout (paper Eq. 1-4 and the authors' published code).

The paper fits a Gaussian p to the objects' x-y positions, compares it with a uniform q over their
x-y bounding box and maps the divergence D to xi = exp(-D).  Four variants (``CLUTTER_VARIANTS``):

``"paper"`` (default)
    Exactly the published formula: D = -1 - ln(2 pi) - ln det(Sigma) - ln q, and D := 0 when
    det(Sigma) <= 0, so xi = 2 pi e det(Sigma) / area.  It reproduces the paper's xi = 1.0 for the
    collinear row and about 0.039 for the authors' 10-object cluster.  Caveats: ln det(Sigma)
    scales as 4 ln s but ln q as -2 ln s, so xi depends on the unit of length (xi(s X) = s^2 xi(X))
    and is not bounded by 1; it jumps from 1 (exactly collinear) to about 0 (a hair off the line);
    and the box is axis-aligned, so only quarter turns and mirror images of a layout keep xi.
``"textbook"``
    The differential-entropy form the paper writes down, D = -h(p) + h(p, q) with
    h(p) = 1 + ln(2 pi) + 1/2 ln det(Sigma) and h(p, q) = -ln q, so xi = 2 pi e sqrt(det Sigma) /
    area.  It is scale-invariant, but it is not a true divergence (the Gaussian has mass outside
    the box, where q is taken as constant anyway), so D can be negative and xi can exceed 1.
``"spread"``
    Our well-posed variant: the mean squared pairwise distance of the objects over the largest
    squared pairwise distance (the squared diameter), which equals 2 tr(Sigma) / diameter^2.
    See ``_spread`` for why it is well posed.
``"scale_free"``
    The published formula on the positions divided by their RMS spread (the root mean squared
    x-y distance of the objects from their centroid): xi = 2 pi e det(Sigma) / (area r^2).  The
    same as ``"paper"`` in every other respect (the row's 1.0, the jump off the line, the
    axis-aligned box), but free of the unit and of the table's size: scaling or translating a
    layout keeps it.  Not bounded by 1 (a uniform 4 x 5 grid gives about 1.04).

Units.  ``"paper"`` is in square metres: det(Sigma) is a length^4 and the box's area a length^2,
so its xi has the unit of an area and grows with the square of the table's size.  The layout
``unit`` (``LENGTH_UNITS``; metres by default, as every layout file and the paper) says what
the coordinates are in; they are converted to metres first, so ``clutteredness(xy_cm,
unit="cm")`` is the paper's value of the same table and ``clutteredness(xy_cm)`` 10^4 times it.
``CLUTTER_UNITS`` names the unit of each variant's value; the other three are pure numbers
and ignore ``unit``.

Degenerate layouts.  "Collinear" means det(Sigma) <= COLLINEAR_RTOL * tr(Sigma)^2 (det and tr^2
both scale as length^4, so the test does not depend on the unit; float round-off of a rotated
or translated row gives a ratio of about 1e-16, far below the tolerance).  "Coincident" means all
points agree to COINCIDENT_RTOL of their largest coordinate.
- ``"paper"``: D := 0, xi = 1 for both (the published convention; the published code's plain
  ``det <= 0`` test misses a rotated row, whose round-off det is tiny but positive).
- ``"textbook"``: for a collinear layout a 2-D Gaussian has no density, so p and q are both taken
  on the line: p = 1-D Gaussian with the variance along the line, q = uniform over the objects'
  extent along the line (for an axis-aligned row that is the spec's q = 1/range), giving
  D = ln(extent) - 1/2 ln(2 pi e var) -- the same formula one dimension down, orientation-free.
  All-coincident points raise ValueError: the variant is scale-invariant, so shrinking any layout
  to a point keeps that layout's value, and the limit depends on the shape it came from.
- ``"spread"``: collinear layouts need no special case; coincident points raise ValueError for the
  same reason as "textbook" (0 / 0, no scale to compare with).
- ``"scale_free"``: as ``"paper"`` for collinear layouts (1.0); coincident points raise ValueError
  (there is no spread to divide by).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.spatial.distance import pdist

CLUTTER_VARIANTS: tuple[str, ...] = ("paper", "textbook", "spread", "scale_free")
DEFAULT_CLUTTER_VARIANT = "paper"
# The unit of each variant's value: the published formula's xi is an area (positions in metres).
CLUTTER_UNITS: dict[str, str] = {"paper": "m²", "textbook": "1", "spread": "1", "scale_free": "1"}
# Units a layout's coordinates may be given in, as metres per unit.
LENGTH_UNITS: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001}
DEFAULT_LENGTH_UNIT = "m"  # every layout file, the paper and the planners
# Collinear when det(Sigma) <= COLLINEAR_RTOL * tr(Sigma)^2, i.e. the minor axis's variance is
# below about 1e-12 of the major one's (sub-micron jitter on a metre-long row).
COLLINEAR_RTOL = 1e-12
# Coincident when every coordinate spread is below this fraction of the largest |coordinate|
# (the mean of equal floats is itself only equal to round-off).
COINCIDENT_RTOL = 1e-12
TWO_PI_E = 2.0 * math.pi * math.e  # exp(1 + ln(2 pi)): the Gaussian entropy constant in 2-D


def clutteredness(
    xy: Any, *, variant: str = DEFAULT_CLUTTER_VARIANT, unit: str = DEFAULT_LENGTH_UNIT
) -> float:
    """Clutteredness xi of the objects at ``xy`` (only the x and y columns are used).

    Shape: xy (N, 2) or (N, 3), N >= 2 -> float.  ``unit``: what the coordinates are in (one of
    ``LENGTH_UNITS``, metres by default); only "paper" depends on it (its value is in m², see
    ``CLUTTER_UNITS``).  See the module docstring for the variants and their degenerate cases.
    Raises ValueError on bad input, and for coincident objects under "textbook", "spread" and
    "scale_free".
    """
    try:
        arr = np.asarray(xy, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"xy must be a numeric array, got {type(xy).__name__}") from exc
    if arr.ndim != 2:
        raise ValueError(f"xy must be a 2-D array of shape (N, 2) or (N, 3), got {arr.shape}")
    if arr.shape[1] not in (2, 3):
        raise ValueError(f"xy must have 2 or 3 columns (x, y[, z]), got {arr.shape[1]}")
    if arr.shape[0] < 2:
        raise ValueError(f"clutteredness needs at least 2 objects, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("xy must be finite (no NaN or inf)")
    if not isinstance(variant, str) or variant not in CLUTTER_VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; valid: {', '.join(CLUTTER_VARIANTS)}")
    if not isinstance(unit, str) or unit not in LENGTH_UNITS:
        raise ValueError(f"unknown unit {unit!r}; valid: {', '.join(LENGTH_UNITS)}")

    points = arr[:, :2]
    centred = points - points.mean(axis=0)
    scale = float(np.abs(centred).max())
    coincident = scale <= COINCIDENT_RTOL * float(np.abs(points).max())
    if coincident and variant == "paper":
        return 1.0  # det(Sigma) = 0: the published KL := 0
    if coincident:
        raise ValueError(
            f"all objects coincide: the {variant!r} clutteredness is scale-invariant and has no "
            "value for a single point"
        )
    # Work in units of the spread, free of under- or overflow for tiny or huge coordinates.
    unit_points = centred / scale
    if variant == "paper":
        return _paper(unit_points, scale * LENGTH_UNITS[unit])
    if variant == "scale_free":
        # Positions over their RMS spread r: (centred / r) = unit_points / (r / scale).
        rms = math.sqrt(float(np.mean(np.sum(unit_points**2, axis=1))))
        return _paper(unit_points, 1.0 / rms)
    return _textbook(unit_points) if variant == "textbook" else _spread(unit_points)


def _covariance(centred: np.ndarray) -> np.ndarray:
    """Unbiased sample covariance of centred points.  Shape: (N, 2) -> (2, 2)."""
    return centred.T @ centred / (len(centred) - 1)


def _is_collinear(cov: np.ndarray) -> bool:
    return float(np.linalg.det(cov)) <= COLLINEAR_RTOL * float(np.trace(cov)) ** 2


def _box_area(centred: np.ndarray) -> float:
    """Area of the axis-aligned x-y bounding box.  Shape: (N, 2) -> float.

    Only called for non-collinear points, whose box has two non-zero sides: the spec's
    q = 1/range for a box with a zero side applies to the collinear case only.
    """
    return float(np.prod(np.ptp(centred, axis=0)))


def _paper(unit: np.ndarray, scale: float) -> float:
    """Published formula for points ``scale * unit`` (metres).  Shape: (N, 2) centred -> float.

    det(Sigma) = scale^4 det(Sigma_unit) and area = scale^2 area_unit, hence the 2 ln(scale).
    """
    cov = _covariance(unit)
    if _is_collinear(cov):
        return 1.0  # the published KL := 0 for det(Sigma) <= 0
    ln_det = math.log(np.linalg.det(cov)) + 4.0 * math.log(scale)
    ln_area = math.log(_box_area(unit)) + 2.0 * math.log(scale)
    kl = -1.0 - math.log(2.0 * math.pi) - ln_det + ln_area  # ln q = -ln area
    with np.errstate(over="ignore"):  # xi grows as scale^2: inf only for absurd scales
        return float(np.exp(-kl))


def _textbook(unit: np.ndarray) -> float:
    """exp(-D) with D = -h(p) + h(p, q).  Shape: (N, 2) centred, scaled points -> float."""
    cov = _covariance(unit)
    if _is_collinear(cov):
        # One dimension down: p and q both on the line through the points.
        _, vectors = np.linalg.eigh(cov)
        along = unit @ vectors[:, -1]  # eigh sorts ascending: the last axis is the line
        extent = float(np.ptp(along))
        variance = float(np.trace(cov))  # = variance along the line (the other is ~0)
        return math.sqrt(TWO_PI_E * variance) / extent
    return TWO_PI_E * math.sqrt(np.linalg.det(cov)) / _box_area(unit)


def _spread(unit: np.ndarray) -> float:
    """Mean over max squared pairwise distance.  Shape: (N, 2) centred, scaled points -> float.

    Well posed where the others are not:
    - depends only on pairwise distances, so it is invariant to translation, any rotation,
      mirroring and permutation, and (a ratio of two squared lengths) to the unit of length;
    - lies in (0, 1]: the mean of the squared distances is at most their maximum, and is positive
      unless all points coincide; xi = 1 exactly when all pairs are equally far apart (two
      points, an equilateral triangle);
    - is defined for collinear layouts without a special case (an evenly spaced row of 5: 5/16);
    - entropy reading: 2 tr(Sigma) / diameter^2 = exp(-(h_ref - h_iso)), where h_iso is the
      entropy of the isotropic Gaussian with the objects' total variance tr(Sigma) and h_ref the
      largest such entropy any layout of that diameter can have (unbiased tr(Sigma) is at most
      diameter^2 / 2), so D = h_ref - h_iso >= 0 is a true, unit-free entropy gap;
    - "more clustered -> lower": gathering any subset of objects toward its own centroid keeps
      the centroid, shrinks Sigma in the positive semi-definite order (Sigma(t) = B + t^2 W) and so
      lowers tr(Sigma); with the diameter fixed (e.g. the extreme objects stay put) xi decreases.
    """
    squared = pdist(unit, "sqeuclidean")
    return min(1.0, float(squared.mean() / squared.max()))


__all__ = [
    "CLUTTER_UNITS",
    "CLUTTER_VARIANTS",
    "COINCIDENT_RTOL",
    "COLLINEAR_RTOL",
    "DEFAULT_CLUTTER_VARIANT",
    "DEFAULT_LENGTH_UNIT",
    "LENGTH_UNITS",
    "clutteredness",
]
