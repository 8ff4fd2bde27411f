"""[kernel] The compiled loops of :mod:`sdec_cli.portable`: its elementary functions over
arrays (``power``, ``sin``, ``cos``, ``arccos``, ``exp``, ``log``, ``arctan2``), random draws
built on them (``weibull``, ``standard_normal``), and the 3x3 inverses and products of the
element strain.

The elementwise loops compile the very Python functions of ``portable`` (``njit(pow_)``...),
so an array element and the same value passed to the scalar function give the same bits.
"""

import math

import numpy as np

from numba.extending import register_jitable

from sdec_cli import portable as _p
from sdec_cli._jit import njit

# the scalar functions become callable from compiled code (numba compiles their Python source)
for _f in (_p.exp_, _p.log_, _p.pow_, _p.cbrt_, _p._sin_poly, _p._cos_poly, _p._reduce,
           _p._quadrant, _p.sin_, _p.cos_, _p.tan_, _p.atan_, _p.atan2_, _p.acos_, _p.log1p_,
           _p.expm1_, _p.lgamma_, _p.gamma_):
    register_jitable(_f)

_pow1 = njit(_p.pow_)
pow1 = _pow1  # x^y of two scalars, for the kernels (the rate law)
_exp1 = njit(_p.exp_)
_log1 = njit(_p.log_)
_sin1 = njit(_p.sin_)
_cos1 = njit(_p.cos_)
_acos1 = njit(_p.acos_)
_atan21 = njit(_p.atan2_)


@njit
def pow_array(x, p, out):
    for k in range(x.size):
        out[k] = _pow1(x[k], p)


@njit
def unary_array(x, which, out):
    for k in range(x.size):
        v = x[k]
        if which == 0:
            out[k] = _sin1(v)
        elif which == 1:
            out[k] = _cos1(v)
        elif which == 2:
            out[k] = _acos1(v)
        elif which == 3:
            out[k] = _exp1(v)
        else:
            out[k] = _log1(v)


@njit
def atan2_array(y, x, out):
    for k in range(y.size):
        out[k] = _atan21(y[k], x[k])


def power(x, p: float) -> np.ndarray:
    """``x ** p`` elementwise (``portable.pow_``), same shape as ``x``."""
    a = _flat(x)
    out = np.empty_like(a)
    pow_array(a, float(p), out)
    return out.reshape(np.shape(x))


def _apply(x, which):
    a = _flat(x)
    out = np.empty_like(a)
    unary_array(a, which, out)
    return out.reshape(np.shape(x))


def sin(x) -> np.ndarray:
    return _apply(x, 0)


def cos(x) -> np.ndarray:
    return _apply(x, 1)


def arccos(x) -> np.ndarray:
    return _apply(x, 2)


def exp(x) -> np.ndarray:
    return _apply(x, 3)


def log(x) -> np.ndarray:
    return _apply(x, 4)


def arctan2(y, x) -> np.ndarray:
    a, b = _flat(y), _flat(x)
    out = np.empty_like(a)
    atan2_array(a, b, out)
    return out.reshape(np.shape(y))


def _flat(x):
    return np.ascontiguousarray(x, dtype=np.float64).reshape(-1)


def weibull(rng, k: float, m: int) -> np.ndarray:
    """m draws of a Weibull law of modulus k and scale 1, by inversion of ``rng.random`` (the
    generator's own ``weibull`` calls the C library's log and pow)."""
    u = rng.random(m)
    return power(-log(1.0 - u), 1.0 / k)


def standard_normal(rng, m: int) -> np.ndarray:
    """m standard normal draws by the Box-Muller transform of ``rng.random`` pairs."""
    u1 = 1.0 - rng.random(m)  # (0, 1]
    u2 = rng.random(m)
    return np.sqrt(-2.0 * log(u1)) * cos((2.0 * math.pi) * u2)


@njit
def sym3_pinv(b, out, rel):
    """Inverse of each symmetric 3x3 ``b[e]`` into ``out[e]``: by cofactors where its
    determinant is above ``rel`` times the cube of its trace, otherwise the pseudo-inverse
    from a Jacobi eigen-decomposition (eigenvalues below 1e-12 of the largest dropped)."""
    for e in range(b.shape[0]):
        m = b[e]
        tr = m[0, 0] + m[1, 1] + m[2, 2]
        c00 = m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1]
        c01 = m[1, 2] * m[2, 0] - m[1, 0] * m[2, 2]
        c02 = m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]
        det = m[0, 0] * c00 + m[0, 1] * c01 + m[0, 2] * c02
        if abs(det) > rel * tr * tr * tr:
            out[e, 0, 0] = c00 / det
            out[e, 1, 0] = c01 / det
            out[e, 2, 0] = c02 / det
            out[e, 0, 1] = (m[0, 2] * m[2, 1] - m[0, 1] * m[2, 2]) / det
            out[e, 1, 1] = (m[0, 0] * m[2, 2] - m[0, 2] * m[2, 0]) / det
            out[e, 2, 1] = (m[0, 1] * m[2, 0] - m[0, 0] * m[2, 1]) / det
            out[e, 0, 2] = (m[0, 1] * m[1, 2] - m[0, 2] * m[1, 1]) / det
            out[e, 1, 2] = (m[0, 2] * m[1, 0] - m[0, 0] * m[1, 2]) / det
            out[e, 2, 2] = (m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]) / det
            continue
        a = m.copy()
        v = np.eye(3)
        for _ in range(50):
            off = a[0, 1] * a[0, 1] + a[0, 2] * a[0, 2] + a[1, 2] * a[1, 2]
            if off == 0.0:
                break
            for p in range(2):
                for q in range(p + 1, 3):
                    apq = a[p, q]
                    if apq == 0.0:
                        continue
                    theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                    t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                    c = 1.0 / math.sqrt(t * t + 1.0)
                    s = t * c
                    for k in range(3):
                        akp, akq = a[k, p], a[k, q]
                        a[k, p] = c * akp - s * akq
                        a[k, q] = s * akp + c * akq
                    for k in range(3):
                        apk, aqk = a[p, k], a[q, k]
                        a[p, k] = c * apk - s * aqk
                        a[q, k] = s * apk + c * aqk
                    a[p, q] = 0.0
                    a[q, p] = 0.0
                    for k in range(3):
                        vkp, vkq = v[k, p], v[k, q]
                        v[k, p] = c * vkp - s * vkq
                        v[k, q] = s * vkp + c * vkq
        top = max(abs(a[0, 0]), abs(a[1, 1]), abs(a[2, 2]))
        for r in range(3):
            for s2 in range(3):
                acc = 0.0
                for k in range(3):
                    lam = a[k, k]
                    if top > 0.0 and abs(lam) > 1e-12 * top:
                        acc += v[r, k] * v[s2, k] / lam
                out[e, r, s2] = acc


@njit
def matmul3(a, b, out):
    """``out[e] = a[e] b[e]`` for stacks of 3x3 matrices, each entry summed k = 0, 1, 2."""
    for e in range(a.shape[0]):
        for r in range(3):
            for c in range(3):
                out[e, r, c] = a[e, r, 0] * b[e, 0, c] + a[e, r, 1] * b[e, 1, c] + \
                    a[e, r, 2] * b[e, 2, c]
