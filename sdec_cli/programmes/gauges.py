"""The extensometers of the uniaxial programmes, as a laboratory fixes them on a specimen.

:class:`Gauge`: the specimen elements in layers of two mean radii along z; a gauge spans
``n`` layers, and its opening is the largest axial elongation over every position along the
axis (the crack is followed wherever it forms).  :class:`LateralRing`: the outer elements at
mid-height (surface within 0.3 mean radii of the lateral face, |z - H/2| < H/8) and their
outward normals; the radial strain is their mean relative radial displacement.
"""

from __future__ import annotations

import numpy as np

from sdec_cli.state import SPECIMEN


class Gauge:
    def __init__(self, sim, spec, length: float):
        e = sim.state.elements
        n = sim.n_spec
        self.sim = sim
        r_mean = float(e.radius[:n].mean())
        self.layer_h = 2.0 * r_mean
        z = e.pos0[:n, 2]
        self.layer = np.clip((z / self.layer_h).astype(np.int64), 0, None)
        self.n_layers = int(self.layer.max()) + 1
        self.layer_count = np.bincount(self.layer, minlength=self.n_layers)
        want = length or 0.25 * spec.height
        self.n_gauge = int(max(1, min(round(want / self.layer_h), self.n_layers - 1)))
        self.length = self.n_gauge * self.layer_h

    def opening(self) -> float:
        """Largest axial elongation over a window of the gauge length (m; tension-positive)."""
        e = self.sim.state.elements
        n = self.sim.n_spec
        uz = e.pos[:n, 2] - e.pos0[:n, 2]
        cnt = self.layer_count
        mean = np.bincount(self.layer, uz, minlength=self.n_layers) / np.maximum(cnt, 1)
        k = self.n_gauge
        ok = (cnt[k:] > 0) & (cnt[:-k] > 0)
        d = (mean[k:] - mean[:-k])[ok]
        return float(d.max()) if len(d) else 0.0


class LateralRing:
    def __init__(self, sim, spec):
        """Outer elements for the radial strain and their outward unit normals at t = 0."""
        self.sim = sim
        e = sim.state.elements
        spec_el = e.group == SPECIMEN
        r_mean = float(e.radius[spec_el].mean())
        p = e.pos0
        mid = np.abs(p[:, 2] - spec.height / 2) < spec.height / 8
        if spec.shape == "cylinder":
            r = np.sqrt(p[:, 0] * p[:, 0] + p[:, 1] * p[:, 1])
            outer = spec_el & mid & (spec.diameter / 2 - (r + e.radius) < 0.3 * r_mean)
            nrm = np.zeros_like(p)
            nrm[outer, :2] = p[outer, :2] / r[outer, None]
            self.ref = r
        else:
            hx, hy = spec.width / 2, spec.depth / 2
            gx = hx - (np.abs(p[:, 0]) + e.radius) < 0.3 * r_mean
            gy = hy - (np.abs(p[:, 1]) + e.radius) < 0.3 * r_mean
            outer = spec_el & mid & (gx | gy)
            nrm = np.zeros_like(p)
            nrm[outer & gx, 0] = np.sign(p[outer & gx, 0])
            nrm[outer & gy & ~gx, 1] = np.sign(p[outer & gy & ~gx, 1])
            self.ref = np.where(gx, np.abs(p[:, 0]), np.abs(p[:, 1]))
        self.outer = np.flatnonzero(outer)
        self.normal = nrm[self.outer]

    def strain(self) -> float:
        """Mean relative radial displacement of the outer elements at mid-height."""
        if not len(self.outer):
            return 0.0
        e = self.sim.state.elements
        u = e.pos[self.outer] - e.pos0[self.outer]
        nrm = self.normal  # u . n, x + y + z in that order
        ur = u[:, 0] * nrm[:, 0] + u[:, 1] * nrm[:, 1] + u[:, 2] * nrm[:, 2]
        return float(np.mean(ur / self.ref[self.outer]))
