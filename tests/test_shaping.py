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
