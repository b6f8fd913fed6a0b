import math

from hypothesis import assume, given, strategies as st

from omr_rt.control.shaping import shaping

# bounds as the config allows them: lower + delta <= 0 <= upper - delta
lowers = st.floats(-5.0, -0.01)
uppers = st.floats(0.01, 5.0)
fractions = st.floats(0.01, 0.99)
speeds = st.floats(-20.0, 20.0, allow_nan=False)


@st.composite
def bounds(draw):
    lo, hi = draw(lowers), draw(uppers)
    delta = draw(fractions) * min(-lo, hi)
    return lo, hi, delta


@given(bounds(), speeds)
def test_range_and_sign(b, v):
    lo, hi, d = b
    f = shaping(v, lo, hi, d)
    assert -1.0 <= f <= 1.0
    assert v * f <= 0.0  # Proposition 1


@given(bounds())
def test_values_at_the_four_breakpoints(b):
    lo, hi, d = b
    assert shaping(lo, lo, hi, d) == 1.0
    assert abs(shaping(lo + d, lo, hi, d)) < 1e-12
    assert shaping(hi - d, lo, hi, d) == 0.0
    assert math.isclose(shaping(hi, lo, hi, d), -1.0, abs_tol=1e-12)


@given(bounds(), st.sampled_from([0, 1, 2, 3]))
def test_continuous_at_breakpoints(b, which):
    lo, hi, d = b
    point = (lo, lo + d, hi - d, hi)[which]
    eps = 1e-9 * max(1.0, abs(point))
    left, right = shaping(point - eps, lo, hi, d), shaping(point + eps, lo, hi, d)
    assert abs(left - right) < 1e-6


@given(bounds(), fractions)
def test_dead_zone(b, s):
    lo, hi, d = b
    assume(lo + d < hi - d)
    v = lo + d + s * (hi - lo - 2 * d)
    assert shaping(v, lo, hi, d) == 0.0


@given(bounds(), speeds, speeds)
def test_non_increasing(b, v1, v2):
    lo, hi, d = b
    a, c = min(v1, v2), max(v1, v2)
    assert shaping(a, lo, hi, d) >= shaping(c, lo, hi, d) - 1e-12


def test_band_midpoints():
    assert math.isclose(shaping(-0.2 + 0.00625, -0.2, 0.25, 0.0125), 0.5)
    assert math.isclose(shaping(0.25 - 0.00625, -0.2, 0.25, 0.0125), -0.5)


# The bands are raised cosines of half-period delta: f' = -pi/(2 delta) sin(...), so between two
# samples h apart f changes by at most pi h / (2 delta). A jump anywhere inside a band breaks this.
def lipschitz_bound(delta, h):
    return math.pi / (2.0 * delta) * h * (1.0 + 1e-9) + 1e-12


@given(bounds())
def test_continuous_densely_inside_both_bands(b):
    lo, hi, d = b
    samples = 2001
    for start in (lo, hi - d):  # the lower band [lo, lo + d], the upper band [hi - d, hi]
        h = d / (samples - 1)
        values = [shaping(start + k * h, lo, hi, d) for k in range(samples)]
        steps = [abs(b - a) for a, b in zip(values, values[1:])]
        assert max(steps) <= lipschitz_bound(d, h), (start, steps.index(max(steps)))
        # the whole band is crossed: from 1 to 0 (lower) or from 0 to -1 (upper)
        assert abs(abs(values[0] - values[-1]) - 1.0) < 1e-9


def test_continuous_densely_across_the_whole_range():
    """The paper's bounds, 0.1 mm/s apart from 0.1 m/s below the lower bound to 0.1 m/s above the upper."""
    lo, hi, d = -0.2, 0.25, 0.0125
    h = 1e-4
    values = [shaping(lo - 0.1 + k * h, lo, hi, d) for k in range(int(round((hi - lo + 0.2) / h)) + 1)]
    steps = [abs(b - a) for a, b in zip(values, values[1:])]
    assert max(steps) <= lipschitz_bound(d, h)
    assert max(steps) > 0.5 * lipschitz_bound(d, h)  # the steepest part of a band is sampled


def test_values_at_quarter_points_of_the_bands():
    lo, hi, d = -0.2, 0.25, 0.0125
    quarter = (1.0 + math.sqrt(0.5)) / 2.0  # (1 - cos(-3 pi / 4)) / 2
    assert math.isclose(shaping(lo + d / 4, lo, hi, d), quarter, abs_tol=1e-12)
    assert math.isclose(shaping(lo + 3 * d / 4, lo, hi, d), 1.0 - quarter, abs_tol=1e-12)
    assert math.isclose(shaping(hi - 3 * d / 4, lo, hi, d), -(1.0 - quarter), abs_tol=1e-12)
    assert math.isclose(shaping(hi - d / 4, lo, hi, d), -quarter, abs_tol=1e-12)
    assert shaping(lo - 1e-9, lo, hi, d) == 1.0 and shaping(hi + 1e-9, lo, hi, d) == -1.0
