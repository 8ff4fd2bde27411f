"""Cohesive links at t = 0 and their stiffness and strength (eqs. 1, 6-10; docs/model.md).

Every pair with ``gamma (R_a + R_b) >= D`` is linked (eq. 1), links to platen elements included
(platen-platen pairs are not: both move as one; with ``platen_links = "none"`` no platen
element is linked, it touches the specimen by frictional contact only).  ``D_eq`` is the
initial distance, so the built specimen carries no force.  The interaction surface is ``A = e pi min(R_a, R_b)^2`` (eq. 8) and
the stiffness ``K_n = kappa A / D_eq``, ``K_s = xi K_n``, with (xi, kappa) from

* ``paper``: eqs. 6-7, ``xi = (1 - 2.5 nu)/(1 + nu)``,
  ``kappa = E (2.5 + xi)/(0.825 + 2.65 xi)``;
* ``affine``: the Voigt (affine) moduli of the actual link set inverted for the deck's E and nu.

The Voigt moduli ``E_V, nu_V`` of the built specimen are computed either way from the full
fourth-order affine stiffness of the link set (no isotropy assumed) and reported.
Imports numpy and the neighbour search.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sdec_cli import portable
from sdec_cli.kernels import portable_kernels
from sdec_cli.errors import DeckError, Problem
from sdec_cli.kernels.law_tail import tail_energy_factor
from sdec_cli.kernels.neighbours import find_pairs
from sdec_cli.state import (PAPER_LAW, SPECIMEN, TAIL_LAW, Links, link_parameter_arrays,
                            uniform_parameters)

_VOIGT = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))


def paper_kappa(young: float, xi: float) -> float:
    """kappa of eq. 6 for a given xi = K_s / K_n (the one place eq. 6 is written)."""
    return young * (2.5 + xi) / (0.825 + 2.65 * xi)


def paper_stiffness(young: float, poisson: float) -> tuple[float, float]:
    """(xi, kappa) of eqs. 6-7."""
    xi = (1.0 - 2.5 * poisson) / (1.0 + poisson)
    return xi, paper_kappa(young, xi)


def isotropic_voigt(s_sum: float, xi: float) -> tuple[float, float]:
    """Voigt moduli for isotropic link normals: ``S = sum K_n D^2 / V`` (docs/model.md)."""
    return s_sum * (2 + 3 * xi) / (3 * (4 + xi)), (1 - xi) / (4 + xi)


def affine_stiffness_tensor(normals: np.ndarray, d_eq: np.ndarray, kn: np.ndarray,
                            ks: np.ndarray, weight: np.ndarray, volume: float) -> np.ndarray:
    """6x6 Voigt stiffness (tension-positive) of the link set under an affine strain.

    A link of length D along n under strain eps gets the relative displacement D eps n; its
    tension ``K_n (n.eps.n) D`` along n and its shear ``K_s D (eps n - (n.eps.n) n)`` give the
    stress ``sum D (K_n d_n n + K_s d_t) (x) n / V``, symmetrised.
    """
    c = np.zeros((6, 6))
    w = weight * (d_eq * d_eq) / volume
    for col, (p, q) in enumerate(_VOIGT):
        eps = np.zeros((3, 3))
        if p == q:
            eps[p, p] = 1.0
        else:  # engineering shear strain 1
            eps[p, q] = eps[q, p] = 0.5
        en = portable.matvec3(normals, eps)  # (m, 3) = eps n
        nen = portable.rowdot(en, normals)
        t = (kn * nen)[:, None] * normals + ks[:, None] * (en - nen[:, None] * normals)
        sig = np.array([[float(np.sum(w * t[:, r] * normals[:, s])) for s in range(3)]
                        for r in range(3)])
        sig = 0.5 * (sig + sig.T)
        for row, (r, s) in enumerate(_VOIGT):
            c[row, col] = sig[r, s]
    return c


def axial_moduli(c: np.ndarray) -> tuple[float, float]:
    """(E_z, nu_z) of a uniaxial stress along z from a 6x6 stiffness (NaN if it is singular,
    e.g. a chain or no links at all)."""
    if not np.all(np.isfinite(c)) or portable.cond(c) > 1e12:
        return math.nan, math.nan
    s = portable.inv(c)
    e_z = 1.0 / s[2, 2]
    nu = -0.5 * (s[0, 2] + s[1, 2]) / s[2, 2]
    return float(e_z), float(nu)


@dataclass(frozen=True)
class LinkReport:
    links: int
    platen_links: int
    links_per_element: float
    links_per_element_interior: float
    xi: float
    kappa: float
    voigt_young_modulus: float
    voigt_poisson_ratio: float
    voigt_isotropic_young_modulus: float
    voigt_isotropic_poisson_ratio: float
    interaction_surface_sum: float
    brittle_links: int = 0  # fracture_energy softening: links too long for their G_l

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def _pairs(pos, radius, group, gamma, platens: bool = True):
    """Pairs to link: at least one specimen element; both if not ``platens`` (no links to
    platen elements: ``material.platen_links = "none"``, contact only)."""
    i, j = find_pairs(pos, radius, gamma, 0.0)
    if platens:
        keep = (group[i] == SPECIMEN) | (group[j] == SPECIMEN)
    else:
        keep = (group[i] == SPECIMEN) & (group[j] == SPECIMEN)
    return i[keep].astype(np.int32), j[keep].astype(np.int32)


def strength_factors(m: int, distribution: str, spread: float, rng) -> np.ndarray:
    """m factors of mean 1 and coefficient of variation ``spread`` (1.0 each for "none")."""
    if distribution == "none" or spread == 0.0 or m == 0:
        return np.ones(m)
    if distribution == "lognormal":
        s2 = portable.log1p_(spread * spread)
        return portable_kernels.exp(-0.5 * s2 + math.sqrt(s2) * portable_kernels.standard_normal(rng, m))
    # Weibull of modulus k: CoV^2 = Gamma(1 + 2/k) / Gamma(1 + 1/k)^2 - 1, solved for k
    def cov2(k):
        return portable.exp_(portable.lgamma_(1 + 2 / k) - 2 * portable.lgamma_(1 + 1 / k)) - 1

    lo, hi = 0.05, 1000.0  # cov2 decreases with k
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if cov2(mid) > spread * spread else (lo, mid)
    k = math.sqrt(lo * hi)
    return portable_kernels.weibull(rng, k, m) / portable.gamma_(1 + 1 / k)


def link_strengths(material, d_eq: np.ndarray, kappa: float, seed: int, breakable=None):
    """Per-link (T, c, beta) and the number of links whose softening was clamped to brittle
    (among the ``breakable`` ones if given: a glued platen link never breaks).

    ``paper``: every link has the deck's T, c and beta.  ``strength_distribution``: T and c
    drawn independently, mean the deck's value, coefficient of variation ``strength_spread``.
    ``softening_law = "fracture_energy"``: each link dissipates ``link_fracture_energy`` per
    unit interaction surface when it breaks, so its softening extension is ``2 G_l / T`` whatever
    its length, and ``beta = 2 G_l kappa / (T^2 D_eq) - 1`` (0, brittle, if negative).
    ``"bilinear"``: the tail law's beta by ``link_ductility`` (:func:`tail_beta`), 0 if
    negative.
    """
    m = len(d_eq)
    rng = np.random.default_rng([int(seed), 0x5DEC])  # a stream of its own, apart from packing
    dist, spread = material.strength_distribution, material.strength_spread
    tensile = material.tensile_strength * strength_factors(m, dist, spread, rng)
    cohesion = material.cohesion * strength_factors(m, dist, spread, rng)
    if material.softening_law == "fracture_energy":
        beta = 2.0 * material.link_fracture_energy * kappa / (tensile * tensile * d_eq) - 1.0
    elif material.softening_law == "bilinear":
        beta = tail_beta(material, tensile, d_eq, kappa, breakable)
    if material.softening_law != "paper":
        short = beta < 0.0
        clamped = int(np.sum(short if breakable is None else short & breakable))
        beta = np.maximum(beta, 0.0)
    else:
        beta = np.full(m, material.softening_factor)
        clamped = 0
    return tensile, cohesion, beta, clamped


def tail_beta(material, tensile: np.ndarray, d_eq: np.ndarray, kappa: float, breakable=None):
    """Per-link beta of the tail law (``softening_law = "bilinear"``; negative: too long or
    too weak for its energy).  A link of strength T and length D softens over ``w = beta x_p``
    past its peak ``x_p = T D / kappa`` and dissipates ``T x_p (1/2 + a beta)`` per unit
    surface (``a``: law_tail.tail_energy_factor).  ``link_ductility``: ``energy``, every link
    G_l; ``opening``, every link the w, and ``beta`` the beta, of a link of the deck's T and
    the mean length of the breakable links that dissipates G_l."""
    g = material.link_fracture_energy
    a = tail_energy_factor(material.knee_stress, material.knee_opening)
    x_p = tensile * d_eq / kappa
    if material.link_ductility == "energy":
        return (g / (tensile * x_p) - 0.5) / a
    t0 = material.tensile_strength
    d_mean = float(np.mean(d_eq if breakable is None or not breakable.any() else d_eq[breakable]))
    x_p0 = t0 * d_mean / kappa
    beta0 = (g / (t0 * x_p0) - 0.5) / a
    if material.link_ductility == "beta":
        return np.full(len(d_eq), beta0)
    return beta0 * x_p0 / x_p  # the same opening w = beta0 x_p0


def build_links(pos, radius, group, material, volume: float, interior_mask=None, seed: int = 0):
    """Links (with their per-link law parameters), the uniform law parameters (a
    state.UniformLaw) and the build report for a packing and a deck's [material]."""
    gamma = material.interaction_range
    i, j = _pairs(pos, radius, group, gamma, material.platen_links != "none")
    d = pos[j] - pos[i]
    d_eq = np.linalg.norm(d, axis=1)
    normals = d / d_eq[:, None]
    rmin = np.minimum(radius[i], radius[j])
    area = material.energy_factor * math.pi * (rmin * rmin)
    platen = (group[i] != SPECIMEN) | (group[j] != SPECIMEN)
    weight = np.where(platen, 0.5, 1.0)  # a specimen-platen link is half inside the specimen

    def voigt(xi, kappa):
        kn = kappa * area / d_eq
        return affine_stiffness_tensor(normals, d_eq, kn, xi * kn, weight, volume), kn

    if material.stiffness_law == "paper":
        xi, kappa = paper_stiffness(material.young_modulus, material.poisson_ratio)
        if material.stiffness_ratio > 0:  # eq. 6 with the given xi
            xi = material.stiffness_ratio
            kappa = paper_kappa(material.young_modulus, xi)
    elif material.stiffness_ratio > 0:
        xi = material.stiffness_ratio
        kappa = material.young_modulus / axial_moduli(voigt(xi, 1.0)[0])[0]
    else:
        xi, kappa = _affine_inversion(voigt, material)
    if not (math.isfinite(xi) and math.isfinite(kappa) and kappa > 0):
        raise DeckError(Problem("material.stiffness_law", f"the {material.stiffness_law} law "
                                "cannot be inverted on this link set (too few links to carry a "
                                "3-D stress); use stiffness_law = \"paper\""))
    c, kn = voigt(xi, kappa)
    e_v, nu_v = axial_moduli(c)
    e_iso, nu_iso = isotropic_voigt(float(np.sum(weight * kn * (d_eq * d_eq))) / volume, xi)

    m = len(i)
    breakable = np.ones(m, bool)
    if material.platen_links == "glued":
        breakable[platen] = False
    tensile, cohesion, beta, clamped = link_strengths(material, d_eq, kappa, seed, breakable)
    spec = group == SPECIMEN
    per = np.bincount(i, minlength=len(radius)) + np.bincount(j, minlength=len(radius))
    inner = spec if interior_mask is None else (spec & interior_mask)
    report = LinkReport(
        links=m, platen_links=int(platen.sum()),
        links_per_element=float(per[spec].mean()) if spec.any() else 0.0,
        links_per_element_interior=float(per[inner].mean()) if inner.any() else 0.0,
        xi=float(xi), kappa=float(kappa), voigt_young_modulus=e_v, voigt_poisson_ratio=nu_v,
        voigt_isotropic_young_modulus=float(e_iso), voigt_isotropic_poisson_ratio=float(nu_iso),
        interaction_surface_sum=float(area[~platen].sum()), brittle_links=clamped)
    links = Links(
        i=i, j=j, d_eq=d_eq, area=area, state=np.zeros(m, np.int8), fs=np.zeros((m, 3)),
        d_min=d_eq.copy(), soft=np.zeros(m), fn=np.zeros(m), slip_work=np.zeros(m),
        rupture_work=np.zeros(m), fvec=np.zeros((m, 3)), broken_step=np.full(m, -1, np.int64),
        rupture_mode=np.zeros(m, np.int8), **rotation_arrays(m, material.rotations == "free"),
        **rate_arrays(m, material.rate_law != "none"),
        **link_parameter_arrays(m, breakable=breakable, tensile=tensile, cohesion=cohesion,
                                beta=beta, law_id=TAIL_LAW if material.softening_law ==
                                "bilinear" else PAPER_LAW))
    law = uniform_parameters(
        kappa=kappa, xi=xi, tan_i=portable.tan_(math.radians(material.internal_friction)),
        tan_c=portable.tan_(math.radians(material.contact_friction)),
        alpha=material.unloading_factor, efac=material.energy_factor,
        g_shear=material.shear_fracture_energy, rotations=material.rotations == "free",
        beta_r=material.rolling_stiffness, eta_r=material.rolling_strength,
        beta_t=material.twisting_stiffness, eta_t=material.twisting_strength,
        knee_stress=material.knee_stress, knee_opening=material.knee_opening,
        rate_law=material.rate_law != "none", rate_reference=material.rate_reference,
        rate_exponent=material.rate_exponent, rate_filter_time=material.rate_filter_time,
        rate_energy_exponent=material.rate_energy_exponent)
    return links, law, report


def rotation_arrays(m: int, free: bool) -> dict:
    """The links' moment arrays (state.Links mr, mt, roll_work, tvec): m rows with free
    rotations, none when they are blocked (the paper's model carries no moment)."""
    k = m if free else 0
    return dict(mr=np.zeros((k, 3)), mt=np.zeros(k), roll_work=np.zeros(k),
                tvec=np.zeros((k, 3)))


def rate_arrays(m: int, on: bool) -> dict:
    """The links' arrays of the strain-rate law (state.Links rate, dif): m rows with the law
    (rate 0, factor 1), none without it."""
    k = m if on else 0
    return dict(rate=np.zeros(k), dif=np.ones(k))


def _affine_inversion(voigt, material):
    """xi and kappa such that the Voigt moduli of the link set are the deck's E and nu."""
    nu_t = material.poisson_ratio
    if nu_t >= 0.25:
        raise DeckError(Problem("material.poisson_ratio",
                                f"the affine stiffness law reaches at most 0.25, got {nu_t:g}; "
                                'use stiffness_law = "paper"'))

    def nu_of(xi):
        return axial_moduli(voigt(xi, 1.0)[0])[1]

    xi0 = (1 - 4 * nu_t) / (1 + nu_t)  # isotropic inversion as the first guess
    xi1 = xi0 * 1.05 + 1e-3
    f0, f1 = nu_of(xi0) - nu_t, nu_of(xi1) - nu_t
    for _ in range(8):  # secant on the actual fabric
        if abs(f1) < 1e-10 or f1 == f0:
            break
        xi0, xi1 = xi1, max(1e-6, xi1 - f1 * (xi1 - xi0) / (f1 - f0))
        f0, f1 = f1, nu_of(xi1) - nu_t
    e1 = axial_moduli(voigt(xi1, 1.0)[0])[0]
    return xi1, material.young_modulus / e1
