"""[kernel] Arithmetic whose bits do not depend on the CPU.

numpy picks, at import, a machine-specific loop for many of its functions: ``power``,
``sin``, ``cos``, ``arctan2``, ``arccos``, ``exp`` and ``log`` on float64 arrays have AVX2 or
AVX-512 (SVML) variants whose last bits differ from the baseline loop, and ``@``, ``dot``,
``linalg`` and a vector's ``norm`` go to OpenBLAS/LAPACK kernels chosen by the CPU model.
One last bit of an element's mass is enough for a run to end 0.1-2 % elsewhere (the golden
tier did, on another CPU).  Everything that feeds a result therefore computes through this
module instead:

- the elementary functions below (``exp_``, ``log_``, ``pow_``, ``sin_``, ...), built from
  ``+ - * /`` and ``sqrt`` alone, each exact in IEEE arithmetic: the C library's own are not
  portable either (glibc chooses FMA or SSE2 variants by CPU, and they differ in the last bit
  of about one result in a thousand; Python's ``x ** 2`` is C's ``pow``).  They are plain
  Python; ``portable_kernels`` compiles the same functions for arrays (the same bits);
- small dense linear algebra in plain Python floats, in a fixed order: Gaussian elimination
  with partial pivoting, the cyclic Jacobi method for symmetric eigenvalues.

What stays with numpy is exact or order-fixed on every CPU: ``+ - * /``, ``sqrt``,
comparisons, ``sum`` (numpy's pairwise sum, one order), sorting with ties broken stably.
``tests/unit/test_portable_calls.py`` keeps everything else out of the modules that compute
results.  Accuracy: a few units in the last place over the ranges sdec uses (``gamma_`` a few
hundred, ``pow_`` grows with |y ln x|), tested in tests/unit/test_portable.py; the
trigonometric functions are meant for |x| below 2^20 (about 1e6) and return NaN above 2^52.
"""

from __future__ import annotations

import math

import numpy as np



# ---------------------------------------------------------------------------------------
# Elementary functions from + - * / and sqrt (each of them exact in IEEE 754 arithmetic)
# ---------------------------------------------------------------------------------------
# Written once as plain Python on floats; the array versions below compile these same
# functions with numba (fastmath off: no contraction, no reassociation), so a scalar and an
# array element give the same bits, and both the same on every CPU.  Accuracy: a few units in
# the last place over the ranges sdec uses (tests/unit/test_portable.py).

NUMBA_SOURCE = True  # portable_kernels compiles these functions: part of the kernel cache key

_LN2_HI = 6.93147180369123816490e-01  # ln 2 in two parts: k * _LN2_HI is exact for |k| < 2^20
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e+00
_SQRT_HALF = 0.7071067811865476
_PIO2_1 = 1.57079632673412561417e+00  # pi/2 in three parts, 33 + 33 + 53 bits
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
_TWO_OVER_PI = 6.36619772367581382433e-01
_PI = 3.141592653589793
_HALF_PI = 1.5707963267948966
_SIXTH_PI = 0.5235987755982989
_SQRT3 = 1.7320508075688772
_TAN_PI_12 = 0.2679491924311228  # 2 - sqrt(3)
_INV_FACT = tuple(1.0 / math.factorial(k) for k in range(20))
_INV_ODD = tuple(1.0 / (2 * k + 1) for k in range(24))
_INF = math.inf
_NAN = math.nan
# Lanczos approximation of Gamma, g = 7, nine terms (published coefficients)
_LANCZOS = (0.99999999999980993, 676.5203681218851, -1259.1392167224028, 771.32342877765313,
            -176.61502916214059, 12.507343278686905, -0.13857109526572012,
            9.9843695780195716e-6, 1.5056327351493116e-7)
_LOG_SQRT_2PI = 0.9189385332046728


def exp_(x):
    """e^x: x = k ln 2 + r with |r| <= ln2 / 2, a Taylor polynomial of degree 17 in r."""
    if x != x:
        return x
    if x > 709.782712893384:
        return _INF
    if x < -745.1332191019412:
        return 0.0
    k = math.floor(x * _INV_LN2 + 0.5)
    r = (x - k * _LN2_HI) - k * _LN2_LO
    p = _INV_FACT[17]
    for j in range(16, -1, -1):
        p = p * r + _INV_FACT[j]
    return math.ldexp(p, k)


def log_(x):
    """ln x: x = m 2^e with m in [sqrt(1/2), sqrt(2)), ln m = 2 atanh(s), s = (m-1)/(m+1)."""
    if x != x or x < 0.0:
        return _NAN
    if x == 0.0:
        return -_INF
    if x == _INF:
        return x
    m, e = math.frexp(x)
    if m < _SQRT_HALF:
        m = m * 2.0
        e = e - 1
    f = m - 1.0  # exact (Sterbenz)
    s = f / (2.0 + f)
    z = s * s
    p = _INV_ODD[12]
    for j in range(11, 0, -1):
        p = p * z + _INV_ODD[j]
    lm = 2.0 * s + 2.0 * s * (z * p)
    return e * _LN2_HI + (lm + e * _LN2_LO)


def pow_(x, y):
    """x^y: by repeated squaring for integral |y| <= 64, else exp(y ln x) (x >= 0, or integral y)."""
    if y == 0.0 or x == 1.0:
        return 1.0
    if x != x or y != y:
        return _NAN
    if x == 0.0:
        return 0.0 if y > 0.0 else _INF
    if y == _INF or y == -_INF:
        a = -x if x < 0.0 else x
        if a == 1.0:
            return 1.0
        return _INF if (a > 1.0) == (y > 0.0) else 0.0
    if -64.0 <= y <= 64.0 and math.floor(y) == y:  # integral: by squaring, as x * x * ...
        n = int(y) if y > 0.0 else -int(y)
        r = 1.0
        b = x
        while n > 0:
            if n % 2 == 1:
                r = r * b
            b = b * b
            n = n // 2
        if y > 0.0:
            return r
        return 1.0 / r if r != 0.0 else _INF
    if x < 0.0:
        if x == -_INF or y >= 9007199254740992.0 or y <= -9007199254740992.0:
            v = exp_(y * log_(-x))  # |y| >= 2^53: an even integer
            return v
        if math.floor(y) != y:
            return _NAN
        v = exp_(y * log_(-x))
        return -v if math.floor(y * 0.5) * 2.0 != y else v
    return exp_(y * log_(x))


def cbrt_(x):
    """Cube root: pow, then one Newton step."""
    if x == 0.0 or x != x or x == _INF or x == -_INF:
        return x
    a = -x if x < 0.0 else x
    r = pow_(a, 1.0 / 3.0)
    r = r - (r * r * r - a) / (3.0 * r * r)
    return -r if x < 0.0 else r


def _sin_poly(r):
    z = r * r
    p = -_INV_FACT[19]
    for j in range(17, 0, -2):  # r - r^3/3! + ... +- r^19/19!
        p = p * z + (_INV_FACT[j] if (j // 2) % 2 == 0 else -_INV_FACT[j])
    return p * r


def _cos_poly(r):
    z = r * r
    p = -_INV_FACT[18]
    for j in range(16, -1, -2):  # 1 - r^2/2! + ... + r^18/18!
        p = p * z + (_INV_FACT[j] if (j // 2) % 2 == 0 else -_INV_FACT[j])
    return p


def _reduce(x):
    """(quadrant, r): x = q pi/2 + r, |r| <= pi/4 (k pi/2 in three parts is exact for
    |x| < 2^20 pi/2, about 1.6e6; accuracy falls off above, deterministically)."""
    k = math.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    return k % 4, r


def _quadrant(x, shift):
    """sin x (shift 0) or cos x = sin(x + pi/2) (shift 1) from the reduced argument."""
    if x != x or x > 4503599627370496.0 or x < -4503599627370496.0:  # NaN, inf, |x| > 2^52
        return _NAN
    q, r = _reduce(x)
    q = (q + shift) % 4
    if q == 0:
        return _sin_poly(r)
    if q == 1:
        return _cos_poly(r)
    if q == 2:
        return -_sin_poly(r)
    return -_cos_poly(r)


def sin_(x):
    return _quadrant(x, 0)


def cos_(x):
    return _quadrant(x, 1)


def tan_(x):
    return sin_(x) / cos_(x)


def atan_(x):
    """arctan: |x| > 1 by pi/2 - atan(1/x), above tan(pi/12) by pi/6 + atan((sqrt3 x - 1) /
    (x + sqrt3)), then the Taylor series to x^31."""
    if x != x:
        return x
    a = -x if x < 0.0 else x
    if a == _INF:
        v = _HALF_PI
    else:
        inv = a > 1.0
        if inv:
            a = 1.0 / a
        base = 0.0
        if a > _TAN_PI_12:
            a = (a * _SQRT3 - 1.0) / (a + _SQRT3)
            base = _SIXTH_PI
        z = a * a
        p = -_INV_ODD[15]
        for j in range(14, -1, -1):
            p = p * z + (_INV_ODD[j] if j % 2 == 0 else -_INV_ODD[j])
        v = base + a * p
        if inv:
            v = _HALF_PI - v
    return -v if x < 0.0 else v


def atan2_(y, x):
    if x != x or y != y:
        return _NAN
    if x > 0.0:
        return atan_(y / x)
    if x < 0.0:
        v = atan_(y / x)
        return v + _PI if y >= 0.0 else v - _PI
    if y > 0.0:
        return _HALF_PI
    if y < 0.0:
        return -_HALF_PI
    return 0.0


def acos_(x):
    if x != x or x > 1.0 or x < -1.0:
        return _NAN
    return atan2_(math.sqrt((1.0 - x) * (1.0 + x)), x)


def log1p_(x):
    """ln(1 + x), accurate for small x (the ratio of ln u to u - 1 with u = 1 + x)."""
    u = 1.0 + x
    if u == 1.0:
        return x
    return log_(u) * (x / (u - 1.0))


def expm1_(x):
    """e^x - 1, accurate for small x."""
    u = exp_(x)
    if u == 1.0:
        return x
    if u - 1.0 == -1.0:
        return -1.0
    return (u - 1.0) * (x / log_(u))


def lgamma_(x):
    """ln Gamma(x) for x >= 0.5 (Lanczos)."""
    x = x - 1.0
    a = _LANCZOS[0]
    t = x + 7.5
    for k in range(1, 9):
        a = a + _LANCZOS[k] / (x + k)
    return _LOG_SQRT_2PI + (x + 0.5) * log_(t) - t + log_(a)


def gamma_(x):
    """Gamma(x) for x >= 0.5."""
    return exp_(lgamma_(x))


def cube(x) -> np.ndarray:
    """``x * x * x`` elementwise (numpy's ``x ** 3`` calls the CPU's power loop)."""
    x = np.asarray(x, dtype=np.float64)
    return x * x * x


def norm3(v) -> float:
    """Euclidean length of one 3-vector, summed x, y, z (``np.linalg.norm`` calls BLAS)."""
    x, y, z = (float(c) for c in v)
    return math.sqrt(x * x + y * y + z * z)


def matvec3(a, m) -> np.ndarray:
    """``a @ m.T`` for row vectors ``a`` (k, 3) and a 3x3 ``m``: row k is ``m a_k``, each
    component summed over the columns in order."""
    a = np.asarray(a, dtype=np.float64)
    m = np.asarray(m, dtype=np.float64)
    out = np.empty(a.shape)
    for r in range(3):
        out[:, r] = a[:, 0] * m[r, 0] + a[:, 1] * m[r, 1] + a[:, 2] * m[r, 2]
    return out


def rowdot(a, b) -> np.ndarray:
    """Row-wise dot product of two (k, 3) arrays, x + y + z in that order."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


# ---------------------------------------------------------------------------------------
# Small dense linear algebra (n <= ~10), plain Python floats in a fixed order
# ---------------------------------------------------------------------------------------


def _rows(a):
    return [[float(v) for v in row] for row in np.asarray(a, dtype=np.float64)]


def solve(a, b) -> np.ndarray:
    """x with ``a x = b`` by Gaussian elimination with partial pivoting; ``b`` a vector or a
    matrix of right-hand sides.  Raises ``np.linalg.LinAlgError`` when ``a`` is singular."""
    m = _rows(a)
    n = len(m)
    bb = np.asarray(b, dtype=np.float64)
    vec = bb.ndim == 1
    rhs = _rows(bb.reshape(n, -1))
    for c in range(n):
        p = max(range(c, n), key=lambda r: abs(m[r][c]))
        if m[p][c] == 0.0 or not math.isfinite(m[p][c]):
            raise np.linalg.LinAlgError("singular matrix")
        m[c], m[p] = m[p], m[c]
        rhs[c], rhs[p] = rhs[p], rhs[c]
        for r in range(c + 1, n):
            f = m[r][c] / m[c][c]
            if f != 0.0:
                m[r] = [m[r][k] - f * m[c][k] for k in range(n)]
                rhs[r] = [rhs[r][k] - f * rhs[c][k] for k in range(len(rhs[r]))]
    x = [[0.0] * len(rhs[0]) for _ in range(n)]
    for r in range(n - 1, -1, -1):
        for k in range(len(rhs[0])):
            s = rhs[r][k]
            for c in range(r + 1, n):
                s -= m[r][c] * x[c][k]
            x[r][k] = s / m[r][r]
    out = np.array(x)
    return out[:, 0] if vec else out


def inv(a) -> np.ndarray:
    """The inverse of a small square matrix (``solve`` against the identity)."""
    return solve(a, np.eye(len(a)))


def eigvalsh(a, sweeps: int = 60) -> np.ndarray:
    """Eigenvalues (ascending) of a small symmetric matrix, cyclic Jacobi rotations.

    Uses only ``+ - * /`` and ``sqrt``, in the same order on every machine; converges to
    rounding in a few sweeps for n <= 6."""
    m = _rows(a)
    n = len(m)
    for _ in range(sweeps):
        off = sum(m[p][q] * m[p][q] for p in range(n) for q in range(p + 1, n))
        if off == 0.0:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = m[p][q]
                if apq == 0.0:
                    continue
                theta = (m[q][q] - m[p][p]) / (2.0 * apq)
                t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):  # rotate columns p, q
                    mkp, mkq = m[k][p], m[k][q]
                    m[k][p] = c * mkp - s * mkq
                    m[k][q] = s * mkp + c * mkq
                for k in range(n):  # and rows p, q
                    mpk, mqk = m[p][k], m[q][k]
                    m[p][k] = c * mpk - s * mqk
                    m[q][k] = s * mpk + c * mqk
                m[p][q] = m[q][p] = 0.0
    return np.array(sorted(m[k][k] for k in range(n)))


def cond(a) -> float:
    """2-norm condition number of a small square matrix (singular values from the
    eigenvalues of a^T a); inf when singular."""
    a = np.asarray(a, dtype=np.float64)
    n = a.shape[0]
    ata = [[sum(float(a[k, i]) * float(a[k, j]) for k in range(n)) for j in range(n)]
           for i in range(n)]
    ev = eigvalsh(ata)
    lo, hi = float(ev[0]), float(ev[-1])
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= 0.0:
        return math.inf
    return math.sqrt(hi / lo) if lo > 0.0 else math.inf


def slope(x, y) -> float:
    """Least-squares slope of y against x (``np.polyfit(x, y, 1)[0]``, which goes through
    LAPACK): centred sums, each correctly rounded (``math.fsum``); NaN if x does not vary."""
    xs = [float(v) for v in np.asarray(x, dtype=np.float64).ravel()]
    ys = [float(v) for v in np.asarray(y, dtype=np.float64).ravel()]
    n = len(xs)
    if n < 2 or n != len(ys):
        return math.nan
    xm, ym = math.fsum(xs) / n, math.fsum(ys) / n
    sxx = math.fsum((a - xm) * (a - xm) for a in xs)
    sxy = math.fsum((a - xm) * (b - ym) for a, b in zip(xs, ys))
    return sxy / sxx if sxx > 0.0 and math.isfinite(sxx) else math.nan


def dot(a, b) -> float:
    """Dot product of two vectors, correctly rounded (``a @ b`` calls BLAS)."""
    return math.fsum(float(x) * float(y) for x, y in zip(np.ravel(a), np.ravel(b)))


def matvec(m, v) -> np.ndarray:
    """``m @ v`` for a small matrix, each row a correctly rounded dot product."""
    return np.array([dot(row, v) for row in np.asarray(m, dtype=np.float64)])


