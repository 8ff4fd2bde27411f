"""sdec_cli.portable: the CPU-independent replacements give numpy's answers (to rounding), and
the elementwise functions are exactly the C library's (Python's math) on every element."""

import math
import random

import numpy as np
import pytest

from sdec_cli import portable
from sdec_cli.kernels import portable_kernels


def _ulps(got, want):
    return 0.0 if got == want else abs(got - want) / math.ulp(want)


CASES = [  # (portable, reference, sample, worst ulps allowed)
    (portable.exp_, math.exp, lambda r: r.uniform(-700, 700), 2),
    (portable.log_, math.log, lambda r: math.exp(r.uniform(-700, 700)), 2),
    (portable.log_, math.log, lambda r: r.uniform(0.5, 2.0), 3),
    (portable.sin_, math.sin, lambda r: r.uniform(-50, 50), 3),
    (portable.cos_, math.cos, lambda r: r.uniform(-50, 50), 3),
    (portable.tan_, math.tan, lambda r: r.uniform(-1.5, 1.5), 4),
    (portable.atan_, math.atan, lambda r: r.uniform(-20, 20), 3),
    (portable.acos_, math.acos, lambda r: r.uniform(-1, 1), 4),
    (portable.log1p_, math.log1p, lambda r: r.uniform(-0.5, 2.0), 3),
    (portable.log1p_, math.log1p, lambda r: r.uniform(-1e-8, 1e-8), 4),
    (portable.expm1_, math.expm1, lambda r: r.uniform(-1, 1), 4),
    (portable.cbrt_, lambda x: math.copysign(abs(x) ** (1 / 3), x), lambda r: r.uniform(-1e3, 1e3), 3),
    (lambda x: portable.pow_(x, -0.4), lambda x: x ** -0.4, lambda r: r.uniform(1e-4, 10), 4),
    (lambda x: portable.pow_(x, -2.5), lambda x: x ** -2.5, lambda r: r.uniform(1e-3, 10), 16),
    (lambda x: portable.pow_(x, 3.0), lambda x: x * x * x, lambda r: r.uniform(-10, 10), 1),
    (portable.gamma_, math.gamma, lambda r: r.uniform(1, 41), 400),
]


@pytest.mark.parametrize("k", range(len(CASES)))
def test_elementary_functions_within_a_few_ulps(k):
    f, ref, sample, worst = CASES[k]
    r = random.Random(k)
    xs = [sample(r) for _ in range(5000)]
    assert max(_ulps(f(x), ref(x)) for x in xs) <= worst


def test_special_values():
    assert portable.exp_(0.0) == 1.0 and portable.log_(1.0) == 0.0
    assert portable.exp_(800.0) == math.inf and portable.exp_(-800.0) == 0.0
    assert portable.log_(0.0) == -math.inf and math.isnan(portable.log_(-1.0))
    assert portable.pow_(2.0, 10.0) == 1024.0 and portable.pow_(-2.0, 3.0) == -8.0
    assert portable.pow_(0.0, 2.0) == 0.0 and portable.pow_(0.0, -1.0) == math.inf
    assert math.isnan(portable.pow_(-2.0, 0.5)) and portable.pow_(5.0, 0.0) == 1.0
    assert portable.sin_(0.0) == 0.0 and portable.cos_(0.0) == 1.0
    assert portable.atan2_(0.0, -1.0) == math.pi and portable.atan2_(1.0, 0.0) == math.pi / 2
    assert portable.acos_(1.0) == 0.0 and portable.acos_(-1.0) == math.pi
    assert portable.cbrt_(27.0) == 3.0 and portable.cbrt_(-8.0) == -2.0
    assert portable.lgamma_(1.0) == pytest.approx(0.0, abs=1e-15)


def test_arrays_give_the_bits_of_the_scalar_functions():
    """The compiled loops compile the same Python functions: each element, the same bits."""
    rng = np.random.default_rng(3)
    x = rng.uniform(0.1, 3.0, 2000)
    c = rng.uniform(-1.0, 1.0, 2000)
    a = rng.uniform(-20.0, 20.0, 2000)
    pairs = [(portable_kernels.power(x, -0.4), [portable.pow_(v, -0.4) for v in x]),
             (portable_kernels.sin(a), [portable.sin_(v) for v in a]),
             (portable_kernels.cos(a), [portable.cos_(v) for v in a]),
             (portable_kernels.exp(c), [portable.exp_(v) for v in c]),
             (portable_kernels.log(x), [portable.log_(v) for v in x]),
             (portable_kernels.arccos(c), [portable.acos_(v) for v in c]),
             (portable_kernels.arctan2(c, a), [portable.atan2_(u, v) for u, v in zip(c, a)])]
    for got, want in pairs:
        assert [float(v) for v in got] == [float(v) for v in want]
    assert portable.cube(x.reshape(10, 200)).shape == (10, 200)
    assert [float(v) for v in portable.cube(x)] == [v * v * v for v in x]


def test_random_draws_have_their_laws_moments():
    rng = np.random.default_rng(11)
    z = portable_kernels.standard_normal(rng, 200_000)
    assert abs(z.mean()) < 0.01 and abs(z.std() - 1.0) < 0.01
    k = 4.0
    w = portable_kernels.weibull(rng, k, 200_000)
    assert w.mean() == pytest.approx(math.gamma(1 + 1 / k), rel=0.01)
    again = portable_kernels.weibull(np.random.default_rng(5), k, 10)
    assert again.tobytes() == portable_kernels.weibull(np.random.default_rng(5), k, 10).tobytes()


def test_small_linear_algebra_against_numpy():
    rng = np.random.default_rng(5)
    for n in (2, 3, 6):
        a = rng.normal(size=(n, n)) + n * np.eye(n)
        b = rng.normal(size=n)
        np.testing.assert_allclose(portable.solve(a, b), np.linalg.solve(a, b), rtol=1e-12)
        np.testing.assert_allclose(portable.inv(a), np.linalg.inv(a), rtol=1e-11, atol=1e-13)
        s = a + a.T
        np.testing.assert_allclose(portable.eigvalsh(s), np.linalg.eigvalsh(s), rtol=1e-12,
                                   atol=1e-12)
        assert portable.cond(a) == pytest.approx(np.linalg.cond(a), rel=1e-8)
    with pytest.raises(np.linalg.LinAlgError):
        portable.solve(np.zeros((3, 3)), np.ones(3))
    assert portable.cond(np.zeros((3, 3))) == math.inf
    v = np.array([1.0, 2.0, 3.0])
    assert portable.dot(v, v) == 14.0
    np.testing.assert_array_equal(portable.matvec(np.eye(3) * 2, v), 2 * v)
    assert portable.norm3(v) == math.sqrt(14.0)


def test_slope_is_the_least_squares_line():
    x = np.linspace(0.0, 1.0, 50)
    y = 3.0 * x + 2.0 + 1e-3 * np.sin(40 * x)
    assert portable.slope(x, y) == pytest.approx(np.polyfit(x, y, 1)[0], rel=1e-12)
    assert math.isnan(portable.slope(np.ones(5), x[:5]))  # x does not vary
    assert math.isnan(portable.slope([1.0], [2.0]))


def test_strain_fit_inverse_and_pseudo_inverse():
    rng = np.random.default_rng(7)
    l = rng.normal(size=(20, 3))
    full = l.T @ l  # spans 3-D: the inverse
    flat = l[:, :2].T @ l[:, :2]
    planar = np.zeros((3, 3))
    planar[:2, :2] = flat  # links in a plane: the pseudo-inverse
    b = np.stack([full, planar])
    out = np.zeros_like(b)
    portable_kernels.sym3_pinv(b, out, 1e-9)
    np.testing.assert_allclose(out[0], np.linalg.inv(full), rtol=1e-10)
    np.testing.assert_allclose(out[1], np.linalg.pinv(planar), rtol=1e-9, atol=1e-14)
    a = rng.normal(size=(2, 3, 3))
    prod = np.empty_like(a)
    portable_kernels.matmul3(a, out, prod)
    np.testing.assert_allclose(prod, a @ out, rtol=1e-12)
