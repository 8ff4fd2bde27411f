"""What a calibration leaves in its folder, made from a :class:`~sdec_cli.calibrate.procedure.
Calibration`: ``calibration.toml`` (:func:`calibration_record`), ``samples.csv`` (one row per
sample, :func:`sample_rows`), ``calibrated.toml`` (:func:`calibrated_deck`), the printed report
(:func:`report_text`), and the figures ``sdec plot`` draws from the folder
(:func:`plot_calibration`: the paper's Figs. 5-7 and the strengths).
"""

from __future__ import annotations

import csv
import io
import time
from pathlib import Path

import numpy as np

from sdec_cli import __version__
from sdec_cli.calibrate.procedure import ENERGY_PARAMETER, Calibration, set_statistics
from sdec_cli.deck import resolved_dict
from sdec_cli.errors import UsageError
from sdec_cli.programmes.registry import COMPRESSION, TENSION


# --------------------------------------------------------------------------------------------
# outputs: calibration.toml, samples.csv, calibrated.toml, the printed report

def _per_seed(rnd: dict | None, key: str) -> list:
    return [] if rnd is None else [r[key] for r in rnd["samples"]]


def _elastic_table(rnd: dict) -> dict:
    s = rnd["stats"]
    return {"label": rnd["label"], "stiffness_ratio": rnd["params"].xi,
            "energy_factor": _per_seed(rnd, "energy_factor"),
            "young_modulus_Pa": _per_seed(rnd, "young_modulus_Pa"),
            "poisson_ratio": _per_seed(rnd, "poisson_ratio"),
            "interaction_surface_sum_m2": _per_seed(rnd, "interaction_surface_sum_m2"),
            "voigt_young_modulus_Pa": _per_seed(rnd, "voigt_young_modulus_Pa"),
            "E_over_E_m": [v / s["E"]["mean"] for v in _per_seed(rnd, "young_modulus_Pa")],
            "nu_over_nu_m": [v / s["nu"]["mean"] for v in _per_seed(rnd, "poisson_ratio")],
            "young_modulus": s["E"], "poisson": s["nu"]}


def calibration_record(cal: Calibration, status: str, note: str, executor: str) -> dict:
    """Everything calibration.toml holds (also written, with status 'stopped', on failure)."""
    t = cal.t
    seeds = cal.seeds
    rec: dict = {
        "calibration": {
            "deck": str(cal.deck_path), "sdec_version": __version__, "samples": len(seeds),
            "seeds": seeds, "base_seed": seeds[0], "executor": executor,
            "wall_time_s": time.perf_counter() - cal.t0, "status": status, "note": note,
            "elastic_only": cal.elastic_only, "subset_rounds_at_most": cal.iterations,
            "all_sample_rounds_at_most": cal.passes, "subset": cal.seeds[:cal.subset],
            "elastic_strain": cal.elastic_strain, "softening_law": cal.law,
            "runs": len(cal._cache),
            "steps": int(sum(r.get("steps", 0) for r in cal._cache.values())),
            "kernel_ready_s_max": max((r.get("kernel_ready_s", 0.0)
                                       for r in cal._cache.values()), default=0.0),
            "kernel_ready_note": "the longest wait for the step kernel in any run (a first "
                                 "compile takes tens of seconds; loading numba's cache, "
                                 "shared by the workers, well under one)",
            "eq21_note": "e = (E/E_app)(S/S_app)(l_app/l); sdec's stress uses the nominal "
                         "section and its strain the nominal height, so S_app = S and "
                         "l_app = l: e = E/E_app (times the sample's previous factor)"},
        "targets": {"young_modulus_Pa": t.young_modulus, "poisson_ratio": t.poisson_ratio,
                    "compressive_strength_Pa": t.compressive_strength,
                    "tensile_strength_Pa": t.tensile_strength,
                    cal.energy_key: t.fracture_energy,
                    "elastic_tolerance": t.elastic_tolerance,
                    "strength_tolerance": t.strength_tolerance,
                    "fracture_energy_tolerance": t.fracture_energy_tolerance,
                    "peak_strain_over_elastic_at_most": t.peak_strain_over_elastic,
                    "require_post_peak": t.require_post_peak},
    }
    if cal.affine:
        rec["affine_estimate"] = {
            "seeds": [a["seed"] for a in cal.affine],
            "stiffness_ratio": [a["xi_affine"] for a in cal.affine],
            "energy_factor": [a["energy_factor_affine"] for a in cal.affine],
            "stiffness_ratio_mean": float(np.nanmean([a["xi_affine"] for a in cal.affine])),
            "voigt_young_modulus_deck_Pa": [a["voigt_young_modulus_Pa"] for a in cal.affine],
            "links_per_element": [a["links_per_element"] for a in cal.affine],
            "elements": [a["elements"] for a in cal.affine]}
    if cal.before is not None:
        rec["elastic"] = {"before": _elastic_table(cal.before)}
    if cal.after is not None:
        rec["elastic"]["after"] = _elastic_table(cal.after)
        e21 = [r["energy_factor"] for r in cal.after["samples"]]
        e20 = [cal.e_eq20[s] for s in seeds]
        rec["energy_factor"] = {
            "note": "e belongs to a packing: each seed has its own; calibrated.toml carries "
                    f"the one of seed {seeds[0]} (the deck's run.seed)",
            "seeds": seeds, "before": _per_seed(cal.before, "energy_factor"),
            "after_eq21": e21, "check_eq20": e20,
            "eq20_over_eq21_minus_1": [a / b - 1.0 for a, b in zip(e20, e21)],
            "after": set_statistics(e21)}
    if cal.elastic_final is not None:
        rec["elastic"]["calibrated"] = _elastic_table(cal.elastic_final)
        rec["energy_factor"]["calibrated"] = [cal.params.e(s) for s in seeds]
    strength = {}
    if cal.tension_final is not None:
        ts = cal.tension_final
        strength[TENSION] = {
            "label": ts["label"], "tensile_strength_Pa": _per_seed(ts, "peak_stress_Pa"),
            "strain_at_peak": _per_seed(ts, "strain_at_peak"),
            "fracture_energy_J_per_m2": _per_seed(ts, "fracture_energy_J_per_m2"),
            "crack_fracture_energy_J_per_m2": _per_seed(ts, "crack_fracture_energy_J_per_m2"),
            "peak_strain_over_elastic": _per_seed(ts, "peak_strain_over_elastic"),
            "young_modulus_Pa": _per_seed(ts, "young_modulus_Pa"),
            "poisson_ratio": _per_seed(ts, "poisson_ratio"),
            "kinetic_after_peak_over_elastic_at_peak": _per_seed(
                ts, "kinetic_after_peak_over_elastic_at_peak"),
            "post_peak": _per_seed(ts, "post_peak"), "strength": ts["stats"]["peak"],
            "fracture_energy": ts["stats"]["G_f"],
            "crack_fracture_energy": ts["stats"]["G_crack"],
            "peak_strain": ts["stats"]["peak_strain_over_elastic"],
            "young_modulus": ts["stats"]["E"], "poisson": ts["stats"]["nu"],
            "young_modulus_elastic": ts["stats"]["E_elastic"],
            "poisson_elastic": ts["stats"]["nu_elastic"],
            "work_of_fracture": ts["stats"]["work_of_fracture"],
            "not_followed_reason": _per_seed(ts, "not_followed_reason"),
            "rejected": ts.get("rejected", ""),
            "samples_followed_to_5_percent": ts["stats"]["followed"],
            "samples_without_dynamic_drop": ts["stats"]["no_dynamic_drop"]}
    if cal.compression_final is not None:
        cs = cal.compression_final
        strength[COMPRESSION] = {
            "label": cs["label"], "compressive_strength_Pa": _per_seed(cs, "peak_stress_Pa"),
            "strain_at_peak": _per_seed(cs, "strain_at_peak"),
            "peak_passed": _per_seed(cs, "peak_passed"), "strength": cs["stats"]["peak"],
            "young_modulus": cs["stats"]["E"], "poisson": cs["stats"]["nu"],
            "young_modulus_elastic": cs["stats"]["E_elastic"],
            "poisson_elastic": cs["stats"]["nu_elastic"]}
    if TENSION in strength and COMPRESSION in strength:
        strength["ratio_compression_over_tension"] = (
            strength[COMPRESSION]["strength"]["mean"] / strength[TENSION]["strength"]["mean"])
        strength["paper"] = ("20 samples: sigma_cm 36 MPa, sigma_tm 4.4 MPa; dispersion "
                             "(max - min)/mean 19 % in compression and 31 % in tension, "
                             "std of sigma/sigma_m 0.047 and 0.083")
        strength["dispersions"] = {
            "note": "std/mean is the population standard deviation of sigma/sigma_m; the "
                    "dispersion (max - min)/mean; paper: Hentz et al. 2004, Results: Rupture",
            "tension_std_over_mean": strength[TENSION]["strength"]["std_of_ratio_to_mean"],
            "tension_dispersion": strength[TENSION]["strength"]["dispersion"],
            "compression_std_over_mean":
                strength[COMPRESSION]["strength"]["std_of_ratio_to_mean"],
            "compression_dispersion": strength[COMPRESSION]["strength"]["dispersion"],
            "paper_tension_std_over_mean": 0.083, "paper_tension_dispersion": 0.31,
            "paper_compression_std_over_mean": 0.047, "paper_compression_dispersion": 0.19}
    if strength:
        rec["strength"] = strength
    if cal.elastic_final is not None and status != "stopped":
        p = cal.params
        soft = ENERGY_PARAMETER[cal.law]
        rec["calibrated"] = {
            "stiffness_ratio": p.xi, "energy_factor": p.e(seeds[0]),
            "energy_factor_seed": seeds[0], "tensile_strength_Pa": p.tensile_strength,
            "cohesion_Pa": p.cohesion, "internal_friction_deg": p.internal_friction,
            "softening_law": cal.law, "softening_factor": p.softening_factor,
            "link_fracture_energy_J_per_m2": p.link_fracture_energy,
            "identified": (["stiffness_ratio", "energy_factor"] if cal.elastic_only else
                           ["stiffness_ratio", "energy_factor", "tensile_strength", "cohesion",
                            soft]),
            "held": _held(cal, soft),
            "first_guess": {k: v for k, v in cal.first_guess.as_dict().items()
                            if k != "energy_factor"},
            "jacobian_d_ln_sigma_t_sigma_c_G_over_d_ln_T_c_P": cal.jacobian.tolist()}
        rec["results"] = cal.results()
        rec["results"]["all_reached"] = all(v["reached"] for v in rec["results"].values()
                                            if isinstance(v, dict))
    rec["iterations"] = [
        {"label": r["label"], "kind": r["kind"], "wall_s": r["wall_s"],
         "samples": len(r["samples"]), "new_runs_in_batch": r["new_runs"],
         **{k: v for k, v in r["params"].as_dict().items() if k != "energy_factor"},
         "energy_factor_mean": float(np.mean([e for _, e in r["params"].energy_factor])),
         **_flat_means(r)} for r in cal.rounds]
    return rec


def _flat_means(rnd: dict) -> dict:
    s = rnd["stats"]
    if rnd["kind"] == "elastic":
        return {"young_modulus_mean_Pa": s["E"]["mean"], "poisson_ratio_mean": s["nu"]["mean"]}
    out = {"peak_stress_mean_Pa": s["peak"]["mean"], "peak_dispersion": s["peak"]["dispersion"]}
    if rnd["kind"] == TENSION:
        out.update(fracture_energy_mean_J_per_m2=s["G_f"]["mean"],
                   crack_fracture_energy_mean_J_per_m2=s["G_crack"]["mean"],
                   peak_strain_over_elastic_mean=s["peak_strain_over_elastic"]["mean"],
                   samples_followed_to_5_percent=s["followed"])
    return out


def _held(cal: Calibration, soft: str) -> list[str]:
    held = ["internal_friction"]
    if cal.deck.material.strength_distribution != "none":
        held.append("strength_spread")
    if cal.deck.material.shear_fracture_energy > 0:
        held.append("shear_fracture_energy")
    if cal.elastic_only:
        held += ["tensile_strength", "cohesion", soft]
    return held


SAMPLE_COLUMNS = (
    "sample", "seed", "elements", "links_per_element", "xi_affine", "energy_factor_affine",
    "energy_factor_before", "young_modulus_before_Pa", "poisson_ratio_before",
    "interaction_surface_sum_before_m2", "voigt_young_modulus_before_Pa",
    "energy_factor_after", "energy_factor_eq20", "young_modulus_after_Pa",
    "poisson_ratio_after", "interaction_surface_sum_after_m2",
    "stiffness_ratio_calibrated", "energy_factor_calibrated", "young_modulus_calibrated_Pa",
    "poisson_ratio_calibrated", "interaction_surface_sum_calibrated_m2",
    "tensile_strength_Pa", "strain_at_tensile_peak", "fracture_energy_J_per_m2",
    "crack_fracture_energy_J_per_m2", "peak_strain_over_elastic", "tension_young_modulus_Pa",
    "tension_followed_to_5_percent", "tension_post_peak", "tension_not_followed_reason",
    "tension_young_modulus_elastic_Pa", "work_of_fracture_J_per_m2", "compressive_strength_Pa",
    "strain_at_compressive_peak", "compressive_young_modulus_elastic_Pa",
    "compressive_peak_passed")


def sample_rows(cal: Calibration) -> list[dict]:
    rows = []
    for k, seed in enumerate(cal.seeds):
        row = {c: "" for c in SAMPLE_COLUMNS}
        row.update(sample=k, seed=seed)
        if cal.affine:
            a = cal.affine[k]
            row.update(elements=a["elements"], links_per_element=a["links_per_element"],
                       xi_affine=a["xi_affine"], energy_factor_affine=a["energy_factor_affine"])
        for tag, rnd in (("before", cal.before), ("after", cal.after),
                         ("calibrated", cal.elastic_final)):
            if rnd is None:
                continue
            r = rnd["samples"][k]
            row.update({f"energy_factor_{tag}": r["energy_factor"],
                        f"young_modulus_{tag}_Pa": r["young_modulus_Pa"],
                        f"poisson_ratio_{tag}": r["poisson_ratio"],
                        f"interaction_surface_sum_{tag}_m2": r["interaction_surface_sum_m2"]})
        if cal.before is not None:
            row["voigt_young_modulus_before_Pa"] = cal.before["samples"][k][
                "voigt_young_modulus_Pa"]
        if cal.e_eq20:
            row["energy_factor_eq20"] = cal.e_eq20[seed]
        if cal.elastic_final is not None:
            row["stiffness_ratio_calibrated"] = cal.elastic_final["params"].xi
        if cal.tension_final is not None:
            r = cal.tension_final["samples"][k]
            row.update(tensile_strength_Pa=r["peak_stress_Pa"],
                       strain_at_tensile_peak=r["strain_at_peak"],
                       fracture_energy_J_per_m2=r["fracture_energy_J_per_m2"],
                       crack_fracture_energy_J_per_m2=r["crack_fracture_energy_J_per_m2"],
                       peak_strain_over_elastic=r["peak_strain_over_elastic"],
                       tension_young_modulus_Pa=r["young_modulus_Pa"],
                       tension_followed_to_5_percent=r["followed_to_5_percent"],
                       tension_post_peak=r["post_peak"],
                       tension_not_followed_reason=r.get("not_followed_reason", ""),
                       tension_young_modulus_elastic_Pa=r.get("young_modulus_elastic_Pa", ""),
                       work_of_fracture_J_per_m2=r.get("work_of_fracture_J_per_m2", ""))
        if cal.compression_final is not None:
            r = cal.compression_final["samples"][k]
            row.update(compressive_strength_Pa=r["peak_stress_Pa"],
                       strain_at_compressive_peak=r["strain_at_peak"],
                       compressive_young_modulus_elastic_Pa=r.get(
                           "young_modulus_elastic_Pa", ""),
                       compressive_peak_passed=r["peak_passed"])
        rows.append(row)
    return rows


def _csv_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(SAMPLE_COLUMNS)
    for row in rows:
        w.writerow([repr(v) if isinstance(v, float) else v for v in
                    (row[c] for c in SAMPLE_COLUMNS)])
    return buf.getvalue()


def calibrated_deck(cal: Calibration) -> dict:
    """The deck as given, with the identified parameters (and the base seed's e)."""
    d = resolved_dict(cal.deck)
    if cal.deck.loading.damping is None:  # keep "the programme's default" (0 for hopkinson)
        d["loading"].pop("damping", None)
    p = cal.params
    d["material"].update(stiffness_ratio=p.xi, energy_factor=p.e(cal.seeds[0]),
                         tensile_strength=p.tensile_strength, cohesion=p.cohesion,
                         internal_friction=p.internal_friction)
    if cal.law == "fracture_energy":
        d["material"]["link_fracture_energy"] = p.link_fracture_energy
    else:
        d["material"]["softening_factor"] = p.softening_factor
    d["run"]["seed"] = cal.seeds[0]
    d["title"] = (cal.deck.title + " " if cal.deck.title else "") + "(calibrated)"
    return d


def _header(cal: Calibration, status: str) -> str:
    s = cal.seeds
    return (f"# calibrated by sdec {__version__} `sdec calibrate` from {cal.deck_path} over "
            f"{len(s)} packings (seeds {s[0]}..{s[-1]})\n"
            f"# material.energy_factor belongs to the packing of run.seed = {s[0]}: another "
            "seed or specimen\n# needs its own (per-seed values in calibration.toml). "
            f"material.stiffness_ratio is xi = K_s/K_n.\n"
            f"# {status}: see calibration.toml [results]\n")


def report_text(rec: dict, rows: list[dict]) -> str:
    """The printed report: per-sample tables and the set statistics, before/after."""
    out = []
    c = rec["calibration"]
    out.append(f"sdec calibrate: {c['deck']}, {c['samples']} samples (seeds {c['seeds'][0]}.."
               f"{c['seeds'][-1]}), {c['runs']} runs, {c['wall_time_s']:.1f} s, "
               f"{c['executor']}")
    el = rec.get("elastic", {})
    if "before" in el:
        out.append("")
        out.append("elasticity, before and after the energy criterion (eq. 21; S_app = S, "
                   "l_app = l)")
        out.append(f"{'seed':>6} {'sum A[m2]':>10} {'E_b[GPa]':>9} {'E/E_m':>6} {'nu_b':>7} "
                   f"{'nu/nu_m':>7} {'e eq21':>7} {'e eq20':>7} {'E_a[GPa]':>9} {'E/E_m':>6} "
                   f"{'nu_a':>7} {'nu/nu_m':>7}")
        b, a = el["before"], el.get("after")
        for k, row in enumerate(rows):
            line = (f"{row['seed']:>6} {b['interaction_surface_sum_m2'][k]:>10.4e} "
                    f"{b['young_modulus_Pa'][k] / 1e9:>9.3f} {b['E_over_E_m'][k]:>6.3f} "
                    f"{b['poisson_ratio'][k]:>7.4f} {b['nu_over_nu_m'][k]:>7.3f}")
            if a:
                line += (f" {a['energy_factor'][k]:>7.4f} {row['energy_factor_eq20']:>7.4f} "
                         f"{a['young_modulus_Pa'][k] / 1e9:>9.3f} {a['E_over_E_m'][k]:>6.3f} "
                         f"{a['poisson_ratio'][k]:>7.4f} {a['nu_over_nu_m'][k]:>7.3f}")
            out.append(line)
        for tag in ("before", "after", "calibrated"):
            if tag in el:
                t = el[tag]
                out.append(
                    f"  {tag:<10} xi {t['stiffness_ratio']:.4f}: E_m "
                    f"{t['young_modulus']['mean'] / 1e9:.3f} GPa, dispersion "
                    f"{100 * t['young_modulus']['dispersion']:.1f} %, std(E/E_m) "
                    f"{t['young_modulus']['std_of_ratio_to_mean']:.4f}; nu_m "
                    f"{t['poisson']['mean']:.4f}, dispersion "
                    f"{100 * t['poisson']['dispersion']:.1f} %, std(nu/nu_m) "
                    f"{t['poisson']['std_of_ratio_to_mean']:.4f}")
        if "energy_factor" in rec:
            d = rec["energy_factor"]["eq20_over_eq21_minus_1"]
            out.append(f"  eq. 20 check: e from the strain energies differs from eq. 21 by "
                       f"{100 * min(d):+.2f} .. {100 * max(d):+.2f} %")
    st = rec.get("strength")
    if st:
        out.append("")
        out.append("strength of the calibrated samples")
        out.append(f"{'seed':>6} {'e':>7} {'E[GPa]':>8} {'nu':>7} {'sig_t[MPa]':>10} "
                   f"{'G_f[J/m2]':>9} {'crack[J/m2]':>11} {'eps_pk E/s':>10} {'to 5 %':>6} "
                   f"{'sig_c[MPa]':>10}")
        for row in rows:
            def f(v, scale=1.0, fmt=".3f"):
                return format(v / scale, fmt) if isinstance(v, float) else "-"
            out.append(f"{row['seed']:>6} {f(row['energy_factor_calibrated'], 1, '.4f'):>7} "
                       f"{f(row['young_modulus_calibrated_Pa'], 1e9):>8} "
                       f"{f(row['poisson_ratio_calibrated'], 1, '.4f'):>7} "
                       f"{f(row['tensile_strength_Pa'], 1e6):>10} "
                       f"{f(row['fracture_energy_J_per_m2'], 1, '.2f'):>9} "
                       f"{f(row['crack_fracture_energy_J_per_m2'], 1, '.2f'):>11} "
                       f"{f(row['peak_strain_over_elastic'], 1, '.2f'):>10} "
                       f"{str(row['tension_followed_to_5_percent']):>6} "
                       f"{f(row['compressive_strength_Pa'], 1e6):>10}")
        paper = {TENSION: (31, 0.083), COMPRESSION: (19, 0.047)}
        for name, key in ((TENSION, TENSION), (COMPRESSION, COMPRESSION)):
            if key in st:
                s = st[key]["strength"]
                out.append(f"  sigma_{name[0]}: mean {s['mean'] / 1e6:.3f} MPa, dispersion "
                           f"{100 * s['dispersion']:.1f} % (paper {paper[key][0]} %), "
                           f"std(sigma/sigma_m) {s['std_of_ratio_to_mean']:.4f} (paper "
                           f"{paper[key][1]}); E {st[key]['young_modulus']['mean'] / 1e9:.2f} "
                           f"GPa and nu {st[key]['poisson']['mean']:.3f} in these runs (10-40 "
                           f"% of the peak; on 2-10 %: E "
                           f"{st[key]['young_modulus_elastic']['mean'] / 1e9:.2f} GPa, nu "
                           f"{st[key]['poisson_elastic']['mean']:.3f})")
        if "ratio_compression_over_tension" in st:
            out.append(f"  sigma_c/sigma_t = {st['ratio_compression_over_tension']:.2f}; paper: "
                       + st["paper"])
    if "calibrated" in rec:
        p = rec["calibrated"]
        out.append("")
        out.append(f"calibrated: xi = {p['stiffness_ratio']:.5f}, e = {p['energy_factor']:.5f} "
                   f"(seed {p['energy_factor_seed']}), T = {p['tensile_strength_Pa'] / 1e6:.4f}"
                   f" MPa, c = {p['cohesion_Pa'] / 1e6:.4f} MPa, phi_i = "
                   f"{p['internal_friction_deg']:g} deg, "
                   + (f"G_l = {p['link_fracture_energy_J_per_m2']:.4f} J/m2"
                      if p["softening_law"] == "fracture_energy"
                      else f"beta = {p['softening_factor']:.4f}")
                   + f"; held: {', '.join(p['held'])}")
    if "results" in rec:
        out.append("targets (sample means):")
        for name, r in rec["results"].items():
            if not isinstance(r, dict):
                continue
            extra = (f", followed to 5 % of the peak in {r['samples_followed_to_5_percent']}/"
                     f"{r['samples']}, no dynamic drop in {r['samples_without_dynamic_drop']}"
                     if "samples_followed_to_5_percent" in r else "")
            how = ("at most; checked, not identified" if r.get("bound") else
                   f"tolerance {100 * r['tolerance']:.0f} %")
            out.append(f"  {name:<31} {r['value']:.6g} vs {r['target']:.6g} "
                       f"({100 * r['relative_error']:+.2f} %, {how}{extra}): "
                       f"{'reached' if r['reached'] else 'NOT REACHED'}")
            if r.get("rejected"):
                out.append(f"    rejected (not followed quasistatically): {r['rejected']}")
        ps = rec["results"].get("peak_strain_over_elastic")
        if ps and not ps["reached"]:
            out.append(f"  peak strain: {ps['note']}")
    out.append(f"status: {c['status']}" + (f" - {c['note']}" if c["note"] else ""))
    return "\n".join(out)


def write_outputs(cal: Calibration, out: Path, status: str, note: str,
                  executor: str) -> tuple[dict, list[dict]]:
    """Write calibration.toml, samples.csv and (unless stopped) calibrated.toml into ``out``."""
    import tomli_w

    from sdec_cli.io.writers import write_text_atomic, write_toml_atomic

    rec = calibration_record(cal, status, note, executor)
    rows = sample_rows(cal)
    write_toml_atomic(out / "calibration.toml", rec)
    write_text_atomic(out / "samples.csv", _csv_text(rows))
    if "calibrated" in rec:
        write_text_atomic(out / "calibrated.toml",
                          _header(cal, status) + tomli_w.dumps(calibrated_deck(cal)))
    return rec, rows


# --------------------------------------------------------------------------------------------
# figures (sdec plot on a calibration folder)

def plot_calibration(folder: Path) -> list[str]:
    """PNGs of a calibration folder: E/E_m and nu/nu_m per sample before and after (the paper's
    Figs. 5-6), E against the sum of the interaction surfaces (Fig. 7), and the strengths per
    sample.  Needs matplotlib (``pip install 'sdec[plot]'``)."""
    import tomllib

    folder = Path(folder)
    try:
        rec = tomllib.loads((folder / "calibration.toml").read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise UsageError(f"cannot read {folder / 'calibration.toml'}: {exc}") from None
    from sdec_cli.io.plot import _pyplot

    plt = _pyplot()  # a UsageError without matplotlib
    from matplotlib.ticker import MaxNLocator
    el = rec.get("elastic", {})
    if "before" not in el:
        raise UsageError(f"{folder / 'calibration.toml'} holds no elastic results (the "
                         "calibration stopped before them)")
    seeds = rec["calibration"]["seeds"]
    k = np.arange(1, len(seeds) + 1)
    series = [(tag, el[tag]) for tag in ("before", "after", "calibrated") if tag in el]
    names = {"before": "before (deck's e)", "after": "after the energy criterion",
             "calibrated": "calibrated (xi and e identified)"}
    marks = {"before": "o", "after": "s", "calibrated": "^"}
    written = []
    for fig_no, (key, stat, ylabel, fname) in enumerate((
            ("E_over_E_m", "young_modulus", "E / E_m", "calibration_E.png"),
            ("nu_over_nu_m", "poisson", "nu / nu_m", "calibration_nu.png")), start=5):
        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        for tag, t in series:
            s = t[stat]
            ax.plot(k, t[key], marks[tag], label=f"{names[tag]}: dispersion "
                    f"{100 * s['dispersion']:.1f} %, std {s['std_of_ratio_to_mean']:.3f}")
        ax.axhline(1.0, color="0.6", lw=0.8)
        ax.set_xlabel("sample")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{ylabel} per sample (paper Fig. {fig_no})")
        ax.legend(fontsize=7)
        fig.tight_layout()
        path = folder / fname
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(str(path))
    # Fig. 7: the relation within the deck's packings (left), and what the criterion makes of
    # it (right: the surfaces are rescaled, E no longer follows them)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    for ax, group in ((axes[0], series[:1]), (axes[1], series[1:])):
        for tag, t in group:
            a = np.array(t["interaction_surface_sum_m2"]) * 1e6
            e = np.array(t["young_modulus_Pa"]) / 1e9
            label = names[tag]
            if len(a) >= 3 and np.ptp(a) > 0 and np.ptp(e) > 0:
                r = float(np.corrcoef(a, e)[0, 1])
                fit = np.polyfit(a, e, 1)
                xs = np.array([a.min(), a.max()])
                ax.plot(xs, np.polyval(fit, xs), "-", color="0.6", lw=0.8)
                label += f" (r = {r:.2f})"
            ax.plot(a, e, marks[tag], label=label)
        ax.set_xlabel("sum of the interaction surfaces [mm$^2$]")
        ax.set_ylabel("E [GPa]")
        ax.xaxis.set_major_locator(MaxNLocator(5))
        ax.legend(fontsize=7)
    axes[0].set_title("E against the sum of interaction surfaces (paper Fig. 7)", fontsize=9)
    axes[1].set_title("with the energy criterion", fontsize=9)
    fig.tight_layout()
    path = folder / "calibration_E_vs_surface.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    written.append(str(path))
    st = rec.get("strength", {})
    if TENSION in st or COMPRESSION in st:
        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        for key, col, label in ((TENSION, "tensile_strength_Pa", "sigma_t / sigma_tm"),
                                (COMPRESSION, "compressive_strength_Pa",
                                 "sigma_c / sigma_cm")):
            if key in st:
                v = np.array(st[key][col])
                s = st[key]["strength"]
                ax.plot(k, v / v.mean(), "o" if key == TENSION else "s",
                        label=f"{label}: mean {s['mean'] / 1e6:.2f} MPa, dispersion "
                        f"{100 * s['dispersion']:.1f} %")
        ax.axhline(1.0, color="0.6", lw=0.8)
        ax.set_xlabel("sample")
        ax.set_ylabel("strength / mean")
        ax.set_title("strengths of the calibrated samples")
        ax.legend(fontsize=7)
        fig.tight_layout()
        path = folder / "calibration_strength.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(str(path))
    return written
