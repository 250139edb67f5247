"""Clutteredness xi: published values, hand-computed cases, invariances, clustering, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from planners.clutter import (
    CLUTTER_UNITS,
    CLUTTER_VARIANTS,
    COLLINEAR_RTOL,
    LENGTH_UNITS,
    clutteredness,
)
from planners.layouts import load_layout

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
TWO_PI_E = 2 * math.pi * math.e

# Published row (paper / spec, Baxter base frame, metres) and the authors' 10-object cluster
# ("Baxter2" in pybullet_baxter.py of UNR-RoboticsResearchLab/legible_motion_planner_pybullet).
PUBLISHED_ROW = np.array([[0.58, y, -0.15] for y in (-0.06, -0.26, -0.46, -0.66, -0.86)])
AUTHORS_CLUSTER = np.array(
    [
        [0.379, -0.65],
        [0.484, -0.805],
        [0.589, -0.77],
        [0.579, -0.65],
        [0.704, -0.55],
        [0.759, -0.65],
        [0.799, -0.4],
        [0.524, -0.51],
        [0.629, -0.385],
        [0.479, -0.305],
    ]
)

# Millimetre grid in a 2 m square: no subnormals, repeated points possible.
coord = st.integers(-1000, 1000).map(lambda v: v / 1000.0)
layouts = st.lists(st.tuples(coord, coord), min_size=3, max_size=10).map(np.array)


def rotation(theta: float) -> np.ndarray:
    return np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])


def well_conditioned(xy: np.ndarray) -> bool:
    cov = np.cov(xy.T)
    return bool(np.linalg.det(cov) > 1e-4 * np.trace(cov) ** 2)


def published_formula(xy: np.ndarray) -> float:
    """The spec's statement of the published code, for non-degenerate layouts."""
    cov = np.cov(xy[:, :2].T)
    q = 1.0 / (np.ptp(xy[:, 0]) * np.ptp(xy[:, 1]))
    return math.exp(-(-1 - math.log(2 * math.pi) - math.log(np.linalg.det(cov)) - math.log(q)))


def test_variant_names() -> None:
    assert CLUTTER_VARIANTS == ("paper", "textbook", "spread", "scale_free")
    assert isinstance(CLUTTER_VARIANTS, tuple)
    # The published formula's value is an area (positions in metres); the others are numbers.
    assert CLUTTER_UNITS == {"paper": "m²", "textbook": "1", "spread": "1", "scale_free": "1"}


# --- published and hand-computed values ---------------------------------------------------


def test_published_row_is_one_under_the_paper_formula() -> None:
    assert clutteredness(PUBLISHED_ROW) == 1.0
    assert clutteredness(PUBLISHED_ROW, variant="paper") == 1.0
    assert clutteredness(load_layout("uncluttered_row").positions) == 1.0


def test_published_row_textbook_and_spread_by_hand() -> None:
    # Along the row: variance (0.4^2 + 0.2^2 + 0 + 0.2^2 + 0.4^2) / 4 = 0.1, extent 0.8.
    assert clutteredness(PUBLISHED_ROW, variant="textbook") == pytest.approx(
        math.sqrt(TWO_PI_E * 0.1) / 0.8, rel=1e-12
    )
    # Squared gaps: 4 x 0.04, 3 x 0.16, 2 x 0.36, 1 x 0.64 -> mean 0.2, over 0.64 = 5/16.
    assert clutteredness(PUBLISHED_ROW, variant="spread") == pytest.approx(5 / 16, rel=1e-12)


@pytest.mark.parametrize("side", [0.2, 1.0, 3.0])
def test_square_grid_by_hand(side: float) -> None:
    xy = side * np.array([[0, 0], [1, 0], [0, 1], [1, 1]]) + [0.4, -0.5]
    # Unbiased variance 4 (side/2)^2 / 3 = side^2/3 on each axis, no covariance, box side^2.
    det = (side**2 / 3) ** 2
    assert clutteredness(xy) == pytest.approx(TWO_PI_E * det / side**2, rel=1e-12)
    assert clutteredness(xy, variant="textbook") == pytest.approx(TWO_PI_E / 3, rel=1e-12)
    # Squared distances: 4 sides side^2, 2 diagonals 2 side^2 -> mean 4/3 side^2, max 2 side^2.
    assert clutteredness(xy, variant="spread") == pytest.approx(2 / 3, rel=1e-12)


def test_authors_ten_object_cluster() -> None:
    xi = clutteredness(AUTHORS_CLUSTER)
    assert xi == pytest.approx(0.039, abs=5e-4)  # the spec's "xi about 0.039"
    assert xi == pytest.approx(published_formula(AUTHORS_CLUSTER), rel=1e-12)
    # For non-degenerate layouts paper = textbook * sqrt(det Sigma) in m^2: the unit dependence.
    root_det = math.sqrt(np.linalg.det(np.cov(AUTHORS_CLUSTER.T)))
    textbook = clutteredness(AUTHORS_CLUSTER, variant="textbook")
    assert xi == pytest.approx(textbook * root_det, rel=1e-12)


@FAST
@given(layouts)
def test_paper_variant_is_the_published_formula(xy: np.ndarray) -> None:
    assume(well_conditioned(xy))
    assert clutteredness(xy) == pytest.approx(published_formula(xy), rel=1e-9)


def test_jitter_around_the_row_drops_below_one() -> None:
    jitter = np.array([0.0, 1e-3, -1e-3, 2e-3, 0.0])  # millimetres across the row
    xy = PUBLISHED_ROW.copy()
    xy[:, 0] += jitter
    xi = clutteredness(xy)
    assert 0 < xi < 1
    assert xi == pytest.approx(published_formula(xy), rel=1e-9)
    # The published formula jumps: the smaller the jitter, the nearer 0, not 1.
    smaller = PUBLISHED_ROW.copy()
    smaller[:, 0] += jitter / 10
    assert clutteredness(smaller) < xi


def test_rotated_and_far_translated_rows_stay_collinear() -> None:
    # Round-off makes det(Sigma) tiny but not 0 here; the relative tolerance still sees a line.
    for theta in (0.3, 1.0, math.pi / 4, 2.5):
        xy = PUBLISHED_ROW[:, :2] @ rotation(theta).T + [123.4, -56.7]
        cov = np.cov(xy.T)
        assert np.linalg.det(cov) <= COLLINEAR_RTOL * np.trace(cov) ** 2
        assert clutteredness(xy) == 1.0
        assert clutteredness(xy, variant="textbook") == pytest.approx(
            clutteredness(PUBLISHED_ROW, variant="textbook"), rel=1e-9
        )
        assert clutteredness(xy, variant="spread") == pytest.approx(5 / 16, rel=1e-9)


def test_two_objects() -> None:
    xy = np.array([[0.1, 0.2], [0.4, 0.6]])
    assert clutteredness(xy) == 1.0  # always collinear
    # Along the line: variance d^2 / 2, extent d -> sqrt(2 pi e / 2) = sqrt(pi e).
    assert clutteredness(xy, variant="textbook") == pytest.approx(math.sqrt(math.pi * math.e))
    assert clutteredness(xy, variant="spread") == 1.0


def test_textbook_can_exceed_one_and_spread_cannot() -> None:
    square = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], dtype=float)
    assert clutteredness(square, variant="textbook") > 1
    assert clutteredness(square, variant="spread") <= 1


def test_equilateral_triangle_is_maximally_spread() -> None:
    xy = np.array([[0, 0], [1, 0], [0.5, math.sqrt(3) / 2]])
    assert clutteredness(xy, variant="spread") == pytest.approx(1.0)


def test_coincident_objects() -> None:
    xy = np.full((4, 3), [0.1, 0.2, -0.15])  # 0.1 * 4 / 4 is not exactly 0.1: round-off
    assert clutteredness(xy) == 1.0  # published: det(Sigma) = 0 -> KL = 0
    assert clutteredness(np.zeros((3, 2))) == 1.0
    for variant in ("textbook", "spread", "scale_free"):
        with pytest.raises(ValueError, match="coincide"):
            clutteredness(xy, variant=variant)


# --- invariances ------------------------------------------------------------------------


@FAST
@given(layouts, coord, coord, st.randoms(use_true_random=False))
def test_translation_and_permutation_invariance(xy: np.ndarray, dx: float, dy: float, rng) -> None:
    assume(well_conditioned(xy))
    moved = xy + [10 * dx, 10 * dy]
    order = list(range(len(xy)))
    rng.shuffle(order)
    for variant in CLUTTER_VARIANTS:
        xi = clutteredness(xy, variant=variant)
        assert clutteredness(moved, variant=variant) == pytest.approx(xi, rel=1e-7)
        assert clutteredness(xy[order], variant=variant) == pytest.approx(xi, rel=1e-9)


@FAST
@given(layouts, st.integers(0, 3), st.booleans())
def test_quarter_turns_and_mirrors_keep_every_variant(
    xy: np.ndarray, quarter: int, mirror: bool
) -> None:
    assume(well_conditioned(xy))
    turned = xy @ rotation(quarter * math.pi / 2).T
    if mirror:
        turned[:, 0] *= -1
    for variant in CLUTTER_VARIANTS:
        assert clutteredness(turned, variant=variant) == pytest.approx(
            clutteredness(xy, variant=variant), rel=1e-9
        )


@FAST
@given(layouts, st.floats(0.0, 2 * math.pi))
def test_spread_is_invariant_to_any_rotation(xy: np.ndarray, theta: float) -> None:
    assume(np.ptp(xy, axis=0).max() > 0)
    assert clutteredness(xy @ rotation(theta).T, variant="spread") == pytest.approx(
        clutteredness(xy, variant="spread"), rel=1e-9
    )


def test_paper_and_textbook_depend_on_the_box_orientation() -> None:
    # Documented: the bounding box is axis-aligned, so a 45-degree turn of a square changes xi.
    square = 0.2 * np.array([[0, 0], [1, 0], [0, 1], [1, 1]])
    turned = square @ rotation(math.pi / 4).T
    for variant in ("paper", "textbook"):
        assert clutteredness(turned, variant=variant) != pytest.approx(
            clutteredness(square, variant=variant), rel=1e-3
        )


@FAST
@given(layouts, st.floats(1e-3, 1e3))
def test_scale(xy: np.ndarray, s: float) -> None:
    assume(well_conditioned(xy))
    scaled = s * xy
    for variant in ("textbook", "spread", "scale_free"):
        assert clutteredness(scaled, variant=variant) == pytest.approx(
            clutteredness(xy, variant=variant), rel=1e-9
        )
    # The published formula is not scale-invariant: xi(s X) = s^2 xi(X).
    assert clutteredness(scaled) == pytest.approx(s**2 * clutteredness(xy), rel=1e-9)


@pytest.mark.parametrize("s", [1e-120, 1e100])
def test_extreme_scales_neither_underflow_nor_overflow(s: float) -> None:
    square = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], dtype=float)
    assert clutteredness(s * square) == pytest.approx(s**2 * TWO_PI_E / 9, rel=1e-9)
    assert clutteredness(s * square, variant="textbook") == pytest.approx(TWO_PI_E / 3)
    assert clutteredness(s * square, variant="spread") == pytest.approx(2 / 3)
    assert clutteredness(s * square, variant="scale_free") == pytest.approx(
        clutteredness(square, variant="scale_free"), rel=1e-9
    )
    assert clutteredness(s * PUBLISHED_ROW) == 1.0


@FAST
@given(layouts)
def test_spread_is_bounded(xy: np.ndarray) -> None:
    assume(np.ptp(xy, axis=0).max() > 0)  # not all coincident
    xi = clutteredness(xy, variant="spread")
    assert 0 < xi <= 1


# --- units and the scale-free variant (README "Scientific choices") ----------------------


CLUTTERED = load_layout("cluttered-tools").positions


def test_the_published_formula_depends_on_the_unit_and_the_tables_size() -> None:
    """The figures the README quotes, recomputed."""
    assert clutteredness(CLUTTERED) == pytest.approx(0.0581, abs=5e-5)  # metres
    assert clutteredness(100 * CLUTTERED) == pytest.approx(580.7, abs=0.05)  # centimetres
    assert clutteredness(100 * CLUTTERED, unit="cm") == pytest.approx(clutteredness(CLUTTERED))
    assert clutteredness(1000 * CLUTTERED, unit="mm") == pytest.approx(clutteredness(CLUTTERED))
    centre = CLUTTERED.mean(axis=0)
    for s, expected in ((0.5, 0.0145), (1.5, 0.1307), (2.0, 0.2323)):
        resized = centre + s * (CLUTTERED - centre)
        assert clutteredness(resized) == pytest.approx(expected, abs=5e-5), s
    # A uniform 4 x 5 grid over the same bounding box: less cluttered, by a little.
    low, high = CLUTTERED[:, :2].min(axis=0), CLUTTERED[:, :2].max(axis=0)
    grid = np.array(
        [(x, y) for x in np.linspace(low[0], high[0], 4) for y in np.linspace(low[1], high[1], 5)]
    )
    assert clutteredness(grid) == pytest.approx(0.0953, abs=5e-5)
    # The row's 1.0 holds only while it is exactly straight: its middle object 1 mm off: 0.0004.
    bent = PUBLISHED_ROW.copy()
    bent[2, 0] += 0.001
    assert clutteredness(bent) == pytest.approx(0.00043, abs=5e-6)
    # The paper's Eq. 1-4 as printed (-1/2 ln det Sigma: the "textbook" variant).
    assert clutteredness(CLUTTERED, variant="textbook") == pytest.approx(1.850, abs=5e-4)
    # The scale-free variant of the same tables.
    assert clutteredness(CLUTTERED, variant="scale_free") == pytest.approx(0.777, abs=5e-4)
    assert clutteredness(grid, variant="scale_free") == pytest.approx(1.038, abs=5e-4)
    assert clutteredness(PUBLISHED_ROW, variant="scale_free") == 1.0


def test_the_scale_free_variant_is_the_paper_formula_on_positions_over_their_rms_spread() -> None:
    for xy in (CLUTTERED, AUTHORS_CLUSTER):
        centred = xy[:, :2] - xy[:, :2].mean(axis=0)
        rms = math.sqrt(np.mean(np.sum(centred**2, axis=1)))
        expected = published_formula(centred / rms)
        assert clutteredness(xy, variant="scale_free") == pytest.approx(expected, rel=1e-12)


@FAST
@given(
    layouts,
    st.floats(1e-3, 1e3),
    st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)),
    st.sampled_from(sorted(LENGTH_UNITS)),
)
def test_scale_free_xi_keeps_its_value_when_a_layout_is_scaled_and_moved(
    xy: np.ndarray, s: float, shift: tuple[float, float], unit: str
) -> None:
    assume(well_conditioned(xy))
    moved = s * xy + np.array(shift)
    xi = clutteredness(xy, variant="scale_free")
    assert clutteredness(moved, variant="scale_free") == pytest.approx(xi, rel=1e-6)
    assert clutteredness(moved, variant="scale_free", unit=unit) == pytest.approx(xi, rel=1e-6)
    # The paper's does not: it grows with the square of the scale (and of the unit).
    paper = clutteredness(xy)
    assert clutteredness(moved) == pytest.approx(s**2 * paper, rel=1e-6)
    metres = LENGTH_UNITS[unit]
    assert clutteredness(moved, unit=unit) == pytest.approx((s * metres) ** 2 * paper, rel=1e-6)
    if not 0.999 < s < 1.001:
        assert clutteredness(moved) != pytest.approx(paper, rel=1e-3)


# --- behaviour as objects cluster -------------------------------------------------------


@FAST
@given(
    st.integers(300, 1000),
    st.integers(300, 1000),
    st.lists(st.tuples(st.integers(1, 999), st.integers(1, 999)), min_size=2, max_size=12),
    st.data(),
)
def test_gathering_a_subset_toward_its_centroid_lowers_xi(
    width_mm: int, height_mm: int, interior: list[tuple[int, int]], data: st.DataObject
) -> None:
    """The four box corners stay put (so the box and the diameter do too); a random subset of
    the interior objects is pulled toward its own centroid by a factor t = 1, 0.75, ..., 0."""
    w, h = width_mm / 1000, height_mm / 1000
    corners = np.array([[0, 0], [w, 0], [0, h], [w, h]])
    inside = np.array(interior, dtype=float) / 1000 * [w, h]
    subset = data.draw(
        st.lists(st.integers(0, len(inside) - 1), min_size=2, max_size=len(inside), unique=True)
    )
    group = inside[subset]
    centroid = group.mean(axis=0)
    assume(np.sum((group - centroid) ** 2) > 1e-4 * w * h)  # something to gather

    values = {variant: [] for variant in CLUTTER_VARIANTS}
    for t in (1.0, 0.75, 0.5, 0.25, 0.0):
        moved = inside.copy()
        moved[subset] = centroid + t * (group - centroid)
        xy = np.vstack([corners, moved])
        np.testing.assert_allclose(np.ptp(xy, axis=0), [w, h])  # box kept
        for variant in CLUTTER_VARIANTS:
            values[variant].append(clutteredness(xy, variant=variant))
    for variant, xs in values.items():
        assert all(b < a for a, b in zip(xs, xs[1:], strict=False)), (variant, xs)


# --- errors -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("xy", "message"),
    [
        (np.zeros(4), "2-D array"),
        (np.zeros((2, 2, 2)), "2-D array"),
        (np.zeros((3, 1)), "2 or 3 columns"),
        (np.zeros((3, 4)), "2 or 3 columns"),
        (np.zeros((1, 2)), "at least 2 objects"),
        (np.zeros((0, 3)), "at least 2 objects"),
        (np.array([[0.0, 0.0], [np.nan, 1.0]]), "finite"),
        (np.array([[0.0, np.inf], [1.0, 1.0]]), "finite"),
        ([["a", "b"], ["c", "d"]], "numeric"),
        ([[0.0, 1.0], [2.0]], "numeric"),
    ],
)
def test_bad_positions(xy, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        clutteredness(xy)


@pytest.mark.parametrize("variant", ["Paper", "kl", "", None, 1])
def test_unknown_variant_lists_the_valid_ones(variant) -> None:
    with pytest.raises(ValueError, match="unknown variant.*paper, textbook, spread, scale_free"):
        clutteredness(PUBLISHED_ROW, variant=variant)


@pytest.mark.parametrize("unit", ["metre", "M", "", None, 100])
def test_unknown_unit_lists_the_valid_ones(unit) -> None:
    with pytest.raises(ValueError, match="unknown unit.*m, cm, mm"):
        clutteredness(PUBLISHED_ROW, unit=unit)
