"""Fracture measures that mean what they say: pure functions of history columns (docs/fracture.md,
"The measures").

Nothing here reads a simulation: every function takes arrays (or history rows, dicts of the
``history.csv`` columns) and returns plain numbers, so that each measure can be worked out by
hand on a synthetic history (tests/unit/test_measures.py).  The programmes' ``summary()``
methods call them.

- :func:`elastic_moduli`: E and nu fitted on the elastic range, 2-10 % of the peak on the
  rising branch (the 10-40 % fit of the summary is already in the damaged range in tension);
- :func:`work_of_fracture`: the area under the stress against the gauge opening, from the
  start to the stop, per section (what a laboratory calls G_F), and :func:`energy_split`, the
  same run's energy books per section: bulk (link softening and rupture before the peak),
  crack (after it), sliding, damping, compaction and what is still stored;
- :func:`followed`: the controlled quantity monotone after the peak and the kinetic energy
  below 1 % of the elastic energy at the peak, row by row to the stop; the first row that
  breaks either (or a stress driven through zero) ends what was followed;
- :func:`post_peak_class`: class I (the platen strain keeps growing), class II (it goes back:
  a snap-back followed by the servo), a dynamic drop, or not followed;
- :func:`weighted_mean` and :func:`elastic_ratio`: the Brazilian centre stress, weighted by the
  element volumes, over the nominal 2P/(pi D t) on the elastic range.
"""

from __future__ import annotations


import numpy as np

from sdec_cli import portable

ELASTIC_RANGE = (0.02, 0.10)  # E and nu on the elastic range: 2-10 % of the peak
KINETIC_LIMIT = 0.01          # followed: K < 1 % of the elastic energy at the peak
SETBACK_LIMIT = 0.02          # ... and the controlled quantity never back by 2 % of its rise
THROUGH_ZERO = -0.02          # ... and the stress never below -2 % of the peak (a rebound)
CLASS_II_SETBACK = 0.01       # class II: the platen strain back by 1 % of the strain at the peak
POST_PEAK_DAMPING_AT = 0.9    # loading.post_peak_damping: from the stress below 0.9 of the peak


def window(load: np.ndarray, rise: np.ndarray, peak: float, lo: float, hi: float,
           offset: float = 0.0) -> np.ndarray:
    """The rows of ``rise`` whose load is within [lo, hi] of the load added up to the peak
    (counted from ``offset``: a triaxial test starts its axial phase at the pressure)."""
    a = offset + lo * (peak - offset)
    b = offset + hi * (peak - offset)
    return rise[(load[rise] >= a) & (load[rise] <= b)]


def elastic_moduli(axial: np.ndarray, load: np.ndarray, radial: np.ndarray, rise: np.ndarray,
                   peak: float, sign: float = 1.0, offset: float = 0.0,
                   fit_range: tuple[float, float] = ELASTIC_RANGE) -> dict:
    """E and nu by a least-squares line over ``fit_range`` of the peak on the rising rows
    ``rise``: E the slope of the load (magnitude) against the axial strain (magnitude), nu
    minus the slope of the radial strain against the signed axial strain ``sign * axial``.
    Fewer than 3 rows in the window: only the count."""
    sel = window(load, rise, peak, fit_range[0], fit_range[1], offset)
    out: dict = {"elastic_fit_range_of_peak": list(fit_range), "elastic_fit_points": int(len(sel))}
    if len(sel) >= 3 and peak > 0:
        out["young_modulus_elastic_Pa"] = float(portable.slope(axial[sel], load[sel]))
        out["poisson_ratio_elastic"] = float(-portable.slope(sign * axial[sel], radial[sel]))
    return out


def trapezoid(x: np.ndarray, y: np.ndarray) -> float:
    """The area under y(x) by the trapezoidal rule (x in the order of the rows)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if len(x) < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


def work_of_fracture(opening: np.ndarray, load: np.ndarray, peak: float) -> dict:
    """The work of fracture per section: the area under the stress (magnitude, Pa) against
    the gauge opening (m) from the first row to the last (the stop), J/m^2, and the stress at
    the stop over the peak (how far from full separation the area ends)."""
    if len(load) < 2 or peak <= 0:
        return {}
    return {"work_of_fracture_J_per_m2": trapezoid(opening, load),
            "work_of_fracture_end_over_peak": float(load[-1] / peak)}


def energy_split(peak_row: dict, end_row: dict, section: float) -> dict:
    """The energy books of the run per section (J/m^2) at the stop, split by what dissipated
    it: bulk = link softening and rupture up to the peak (diffuse damage), crack = the same
    after the peak, sliding (links and contacts, all the run), damping (all the run, and after
    the peak alone), compaction; the elastic and kinetic energy still stored and the external
    work of the platens close the balance."""
    def cohesive(r):
        return r["softening_J"] + r["rupture_J"]

    out = {"split_bulk_J_per_m2": cohesive(peak_row) / section,
           "split_crack_J_per_m2": (cohesive(end_row) - cohesive(peak_row)) / section,
           "split_sliding_J_per_m2": end_row["slip_J"] / section,
           "split_damping_J_per_m2": end_row["damping_J"] / section,
           "split_damping_after_peak_J_per_m2": (end_row["damping_J"] - peak_row["damping_J"])
           / section,
           "split_compaction_J_per_m2": end_row["compaction_J"] / section,
           "split_stored_at_end_J_per_m2": (end_row["elastic_J"] + end_row["kinetic_J"])
           / section,
           "external_work_J_per_m2": end_row["external_work_J"] / section}
    return {k: float(v) for k, v in out.items()}


def followed(controlled: np.ndarray, load: np.ndarray, kinetic: np.ndarray,
             elastic_at_peak: float, ipk: int, peak: float,
             name: str = "controlled quantity") -> dict:
    """Whether the post-peak was followed quasistatically, row by row from the peak ``ipk`` to
    the last row: the controlled quantity (gauge opening, radial strain or platen strain) never
    back from its running maximum by more than :data:`SETBACK_LIMIT` of its rise after the
    peak, the kinetic energy below :data:`KINETIC_LIMIT` of the elastic energy at the peak, and
    the stress not driven through zero (below :data:`THROUGH_ZERO` of the peak).  The first row
    that breaks one ends what was followed: ``followed_down_to_over_peak`` is the lowest stress
    before it, over the peak; ``followed`` is True when no row breaks and the stress fell."""
    n = len(load)
    if peak <= 0 or ipk >= n - 1:
        return {"followed": False, "followed_down_to_over_peak": 1.0,
                "not_followed_reason": "the peak was not passed"}
    c = np.asarray(controlled[ipk:], dtype=float)
    lo = np.asarray(load[ipk:], dtype=float) / peak
    ku = np.asarray(kinetic[ipk:], dtype=float) / max(elastic_at_peak, 1e-300)
    rise = max(float(c.max() - c[0]), 1e-300)
    setback = (np.maximum.accumulate(c) - c) / rise
    bad_k = ku > KINETIC_LIMIT
    bad_s = setback > SETBACK_LIMIT
    bad_z = lo < THROUGH_ZERO
    bad = np.flatnonzero(bad_k | bad_s | bad_z)
    first = int(bad[0]) if len(bad) else len(lo)
    out: dict = {"followed_down_to_over_peak": float(lo[:max(first, 1)].min()),
                 "controlled_setback_over_rise": float(setback.max()),
                 "kinetic_max_after_peak_over_elastic_at_peak": float(ku.max())}
    if len(bad):
        at = float(lo[first])
        if bad_k[first]:
            why = (f"dynamic: K/U {ku[first]:.3g} > {KINETIC_LIMIT:g} at {at:.2f} of the peak")
        elif bad_s[first]:
            why = (f"the {name} went back by {setback[first]:.3g} of its rise after the peak "
                   f"at {at:.2f} of the peak")
        else:
            why = f"the stress went through zero ({at:.2f} of the peak)"
        out.update(followed=False, not_followed_reason=why,
                   not_followed_kind="dynamic" if bad_k[first] else "not followed")
    elif lo.min() >= 0.95:
        out.update(followed=False, not_followed_reason="the stress did not fall after the peak")
    else:
        out.update(followed=True, not_followed_reason="")
    return out


def post_peak_class(follow: dict, platen: np.ndarray, ipk: int) -> str:
    """The post-peak class from :func:`followed` and the platen strain (magnitude): class I when
    followed and the platen strain never went back from its running maximum by more than
    :data:`CLASS_II_SETBACK` of the strain at the peak, class II (snap-back, followed) when it
    did; else a dynamic drop or not followed."""
    if follow.get("followed"):
        p = np.asarray(platen[ipk:], dtype=float)
        back = float((np.maximum.accumulate(p) - p).max())
        return "II" if back > CLASS_II_SETBACK * max(abs(float(p[0])), 1e-300) else "I"
    if "not_followed_kind" in follow:
        return "dynamic drop" if follow["not_followed_kind"] == "dynamic" else "not followed"
    return "not reached" if follow.get("not_followed_reason", "").startswith("the peak") \
        else "not followed"


def post_peak_text(cls: str, follow: dict, control: str) -> str:
    """The summary's ``post_peak`` sentence of a servo-controlled run (gauge or lateral)."""
    what = "gauge opening" if control == "gauge" else "radial strain"
    down = round(follow.get("followed_down_to_over_peak", 1.0), 2) + 0.0  # no "-0.00"
    if cls == "I":
        return (f"class I, followed to {down:.2f} of the peak ({what} monotone, K/U < "
                f"{KINETIC_LIMIT:g})")
    if cls == "II":
        return (f"class II (snap-back: the platen moved back), followed to {down:.2f} of the "
                f"peak ({what} monotone, K/U < {KINETIC_LIMIT:g})")
    if cls == "not reached":
        return "not reached"
    return f"{cls}: followed to {down:.2f} of the peak, then {follow['not_followed_reason']}"


def result_lines(res: dict) -> list[str]:
    """The run's lines of these measures (after the result line): the elastic moduli, and in
    tension the work of fracture with its split."""
    out = []
    if "young_modulus_elastic_Pa" in res:
        lo, hi = (100 * f for f in res["elastic_fit_range_of_peak"])
        out.append(f"elastic range: E = {res['young_modulus_elastic_Pa'] / 1e9:.3g} GPa, nu = "
                   f"{res['poisson_ratio_elastic']:.3f} (fit over {lo:.0f}-{hi:.0f} % of the "
                   "peak)")
    if "work_of_fracture_J_per_m2" in res:
        out.append(f"work of fracture {res['work_of_fracture_J_per_m2']:.3g} J/m2 (stress "
                   "against gauge opening, to "
                   f"{round(res['work_of_fracture_end_over_peak'], 2) + 0.0:.2f} of the peak); "
                   f"split: bulk {res['split_bulk_J_per_m2']:.3g}, crack "
                   f"{res['split_crack_J_per_m2']:.3g}, sliding "
                   f"{res['split_sliding_J_per_m2']:.3g}, damping "
                   f"{res['split_damping_J_per_m2']:.3g} J/m2")
    return out


def weighted_mean(values: np.ndarray, weights: np.ndarray) -> float:
    """sum(w v) / sum(w): the mean stress of a set of elements weighted by their volumes."""
    w = np.asarray(weights, dtype=float)
    total = float(w.sum())
    if not len(w) or total <= 0:
        return 0.0
    return float(np.sum(w * np.asarray(values, dtype=float)) / total)


def elastic_ratio(nominal: np.ndarray, measured: np.ndarray, load: np.ndarray, peak: float,
                  fit_range: tuple[float, float] = ELASTIC_RANGE) -> dict:
    """The slope of a measured stress against the nominal one over ``fit_range`` of the peak
    load on the rising branch (the elastic ratio), with the rows it used."""
    ipk = int(np.argmax(load)) if len(load) else 0
    sel = window(np.asarray(load, dtype=float), np.arange(ipk + 1), peak, *fit_range)
    out: dict = {"points": int(len(sel))}
    if len(sel) >= 3 and peak > 0:
        out["ratio"] = float(portable.slope(np.asarray(nominal, float)[sel],
                                            np.asarray(measured, float)[sel]))
    return out



def uniaxial(rows: list[dict], sign: float, rise: np.ndarray, offset: float, control: str,
             programme: str, section: float, cyclic: bool) -> dict:
    """Every measure of this module on a uniaxial (or triaxial) history: the elastic moduli;
    without cycles, what was followed after the peak and the post-peak class judged on the
    controlled quantity (the ``post_peak`` sentence of a servo-controlled run); in tension, the
    work of fracture (gauge opening) and the energy split to the stop."""
    load = np.array([sign * r["axial_stress_Pa"] for r in rows])
    axial = np.array([sign * r["axial_strain"] for r in rows])
    radial = np.array([r["radial_strain"] for r in rows])
    ipk = int(np.argmax(load))
    peak = float(load[ipk])
    out = elastic_moduli(axial, load, radial, rise, peak, sign, offset)
    if cyclic or peak <= 0:
        return out
    controlled = {"gauge": "gauge_opening_m", "lateral": "radial_strain"}.get(control)
    c = np.array([r[controlled] for r in rows]) if controlled else axial
    name = {"gauge": "gauge opening", "lateral": "radial strain"}.get(control, "platen strain")
    kinetic = np.array([r["kinetic_J"] for r in rows])
    follow = followed(c, load, kinetic, rows[ipk]["elastic_J"], ipk, peak, name)
    cls = post_peak_class(follow, axial, ipk)
    out.update(follow, post_peak_class=cls)
    if controlled:
        out["post_peak"] = post_peak_text(cls, follow, control)
    if programme == "tension":
        out.update(work_of_fracture(np.array([r["gauge_opening_m"] for r in rows]), load, peak))
        out.update(energy_split(rows[ipk], rows[-1], section))
    return out


def brazilian(rows: list[dict], splitting_strength: float) -> dict:
    """The Brazilian centre stress on the elastic range: the volume-weighted sigma_xx at the
    centre against 2P/(pi D t) over :data:`ELASTIC_RANGE` of the peak load (its slope), and
    that ratio times the splitting strength: the centre stress an elastic disc would carry at
    the peak load.  A resumed run from before the weighted column has no such rows: nothing."""
    if not rows or "centre_stress_x_weighted_Pa" not in rows[0]:
        return {}
    load = np.array([r["load_N"] for r in rows])
    fit = elastic_ratio(np.array([r["splitting_stress_Pa"] for r in rows]),
                        np.array([r["centre_stress_x_weighted_Pa"] for r in rows]), load,
                        float(load.max()))
    out: dict = {"elastic_fit_range_of_peak": list(ELASTIC_RANGE),
                 "elastic_fit_points": fit["points"]}
    if "ratio" in fit:
        out["centre_stress_x_over_nominal_elastic"] = fit["ratio"]
        out["centre_stress_x_at_peak_elastic_Pa"] = fit["ratio"] * splitting_strength
    return out


def size_effect_fit(depth, strength, tensile_strength: float | None = None) -> dict:
    """Bazant's size effect law ``sigma_N = B f_t / sqrt(1 + d / d_0)`` fitted to nominal
    strengths ``strength`` (Pa) of geometrically similar specimens of sizes ``depth`` (m, one
    value per specimen: seeds repeat a size): the least-squares line of ``1 / sigma_N^2``
    against d, ``Y = A + C d``, gives ``B f_t = 1 / sqrt(A)`` and ``d_0 = A / C``; its
    R^2 (of that line), the brittleness number ``d / d_0`` of each distinct size and, with
    ``tensile_strength``, B.  Fewer than two sizes, or a line that is not
    ``A > 0, C > 0`` (no size effect, or a slope LEFM cannot have): only ``sizes`` and a
    ``note``."""
    d = np.asarray(depth, dtype=float).ravel()
    s = np.asarray(strength, dtype=float).ravel()
    sizes = sorted({float(v) for v in d})
    out: dict = {"sizes_m": sizes, "points": int(len(d))}
    if len(sizes) < 2 or len(d) != len(s) or not np.all(s > 0):
        out["note"] = "needs two sizes at least and positive strengths"
        return out
    y = 1.0 / (s * s)
    c = portable.slope(d, y)
    a = float(np.mean(y)) - c * float(np.mean(d))
    if not (c > 0 and a > 0):
        out.update(note=f"1/sigma_N^2 = {a:.4g} + {c:.4g} d: no positive intercept and slope",
                   intercept=a, slope=c)
        return out
    res = y - (a + c * d)
    tot = y - float(np.mean(y))
    ss_tot = float(np.sum(tot * tot))
    b_ft = 1.0 / float(np.sqrt(a))
    out.update(intercept_per_Pa2=a, slope_per_Pa2_m=c, B_ft_Pa=b_ft, d0_m=a / c,
               r_squared=1.0 - float(np.sum(res * res)) / ss_tot if ss_tot > 0 else 1.0,
               brittleness=[v * c / a for v in sizes])
    if tensile_strength:
        out["B"] = b_ft / tensile_strength
    return out
