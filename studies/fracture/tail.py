"""The tension measures of the tail-law study (docs/fracture.md, "Softening with a tail"), from
`sdec batch` folders of tension runs under gauge control.

    python studies/fracture/tail.py BATCH_DIR[=LABEL] ... [--by KEY[,KEY...]] [--rows]

(a run folder instead of a batch folder is one job)
Per job (``--rows``) or per group of the override keys ``--by`` (mean ± std over the seeds),
from each job's history.csv and the batch's results.csv:

- sigma_t: the peak stress; E: least squares of the stress on the strain over 2-10 % of the
  peak (the rising branch; the summary's E is fitted over 10-40 %);
- eps_pk/(sigma_t/E): the strain at the peak in units of sigma_t / E; E70/E: the secant at the
  first record at or above 70 % of the peak, over E;
- K/U: the largest kinetic energy after the peak over the elastic energy at the peak;
- G crack: the summary's dissipation after the peak per section; W_f: the work of fracture
  as a laboratory measures it, the external work to the end of the run (the stress below 2 %
  of the peak) per section, all of the specimen's dissipation included;
- sigma-w rms: w the gauge opening less its elastic part sigma L_g / E, from 0 at the peak;
  the rms over w (each record weighted by the opening it adds, new openings only) of
  sigma / f_t against Hordijk's curve of the same f_t and the same area under the curve
  (G_f the run's sigma-w area, w_c = 5.14 G_f / f_t), over 0 .. the last opening reached;
  w_end/w_c says how far that is.
"""

from __future__ import annotations

import argparse
import collections
import csv
import math
import tomllib
from pathlib import Path

import numpy as np

from sdec_cli import portable

SECTION = math.pi * 0.016 ** 2 / 4  # the 16 mm cylinder of decks/fracture.toml


def hordijk(u: np.ndarray) -> np.ndarray:
    """sigma / f_t of Hordijk's softening curve at u = w / w_c (0 beyond w_c)."""
    c1, c2 = 3.0, 6.93
    v = (1 + (c1 * u) ** 3) * np.array([portable.exp_(-c2 * x) for x in u]) \
        - u * (1 + c1 ** 3) * portable.exp_(-c2)
    return np.where(u < 1.0, v, 0.0)


def measures(folder: Path, gauge_length: float) -> dict:
    with open(folder / "history.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    col = {k: np.array([float(r[k]) for r in rows]) for k in
           ("axial_stress_Pa", "axial_strain", "gauge_opening_m", "kinetic_J", "elastic_J",
            "external_work_J")}
    s, e = col["axial_stress_Pa"], col["axial_strain"]
    k = int(np.argmax(s))
    peak = float(s[k])
    rise = np.arange(k + 1)
    fit = rise[(s[rise] >= 0.02 * peak) & (s[rise] <= 0.10 * peak)]
    young = portable.slope(e[fit], s[fit])
    at70 = rise[s[rise] >= 0.7 * peak][0]
    out = dict(peak=peak, E=young, eps_pk=float(e[k]) / (peak / young),
               E70=float(s[at70] / e[at70]) / young,
               KU=float(np.max(col["kinetic_J"][k:]) / col["elastic_J"][k]),
               Wf=float(col["external_work_J"][-1]) / SECTION)
    w = col["gauge_opening_m"][k:] - s[k:] * gauge_length / young
    w = w - w[0]
    sig = s[k:] / peak
    keep = [0]  # the records that open the crack further (the servo may close it a little)
    for i in range(1, len(w)):
        if w[i] > w[keep[-1]]:
            keep.append(i)
    w, sig = w[keep], sig[keep]
    dw = np.diff(w)
    area = float(np.sum(0.5 * (sig[1:] + sig[:-1]) * dw)) * peak
    w_c = 5.14 * area / peak
    diff2 = (sig - hordijk(w / w_c)) ** 2
    out.update(sigw_area=area, rms=math.sqrt(float(np.sum(0.5 * (diff2[1:] + diff2[:-1]) * dw))
                                             / float(w[-1])), wend_wc=float(w[-1]) / w_c)
    return out


def jobs(path: Path):
    """The rows of a batch's results.csv, or of one run folder (its summary.toml)."""
    if not (path / "results.csv").exists():
        with open(path / "summary.toml", "rb") as f:
            res = tomllib.load(f)
        flat = {f"result.{k}": v for table in res.values() if isinstance(table, dict)
                for k, v in table.items()}
        return [dict(flat, status="done", folder=".")]
    with open(path / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


COLUMNS = [("peak", "sigma_t MPa", 1e-6, "{:.2f}"), ("E", "E(2-10 %) GPa", 1e-9, "{:.1f}"),
           ("eps_pk", "eps_pk/(sig/E)", 1, "{:.2f}"), ("E70", "E70/E", 1, "{:.3f}"),
           ("KU", "K/U post-peak", 1, "{:.3f}"), ("crack", "G crack J/m2", 1, "{:.1f}"),
           ("Wf", "W_f J/m2", 1, "{:.1f}"), ("sigw_area", "sigma-w area", 1, "{:.1f}"),
           ("rms", "rms vs Hordijk / f_t", 1, "{:.3f}"), ("wend_wc", "w_end/w_c", 1, "{:.2f}")]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("batches", nargs="+", help="BATCH_DIR or BATCH_DIR=LABEL")
    ap.add_argument("--by", default="", help="override keys to group by (comma-separated)")
    ap.add_argument("--rows", action="store_true", help="one row per job")
    args = ap.parse_args(argv)
    keys = [k for k in args.by.split(",") if k]
    groups = collections.OrderedDict()
    for spec in args.batches:
        path, _, label = spec.partition("=")
        batch = Path(path)
        for r in jobs(batch):
            if r["status"] != "done":
                continue
            m = measures(batch / r["folder"], float(r["result.gauge_length_m"]))
            m["crack"] = float(r["result.crack_fracture_energy_J_per_m2"])
            name = [label or batch.name] + [r.get(k, "") for k in keys]
            if args.rows:
                name.append(f"seed {r.get('run.seed', '')}")
            groups.setdefault(tuple(name), []).append(m)
    head = ["batch"] + keys + (["job"] if args.rows else []) + ["n"] + [c[1] for c in COLUMNS]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for name, ms in groups.items():
        cells = list(name) + [str(len(ms))]
        for key, _, scale, fmt in COLUMNS:
            v = np.array([m[key] * scale for m in ms])
            cell = fmt.format(float(np.mean(v)))
            if len(v) > 1:
                cell += " ± " + fmt.format(float(np.std(v)))
            cells.append(cell)
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
