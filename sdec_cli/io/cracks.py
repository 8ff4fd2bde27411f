"""Cracks: every broken link, recorded by the kernel (step, mode), as data and as VTK polydata.

A crack is a link that broke: at the contact point of its two elements at rupture
(``p_a + R_a n``, from the initial positions), with the link normal ``n`` (a to b), the radius
of its interaction surface ``sqrt(A / pi)`` (a disc in ParaView: Glyph filter, disc or
cylinder oriented by ``normal`` and scaled by ``disc_radius``), its time and step of rupture,
its mode (1 tension; 2 shear: the link was sliding on its Mohr-Coulomb limit, eq. 13, when it
broke), its element pair and the angle between its normal and the load axis.

:class:`CrackWriter` writes ``snapshots/cracks_<step>.vtp`` with each snapshot (all cracks so
far) and their time series ``cracks.pvd``.  VTK polydata, which meshio cannot read: each
``.vtp`` with a crack in it has a twin ``cracks_<step>.vtu``, the same cracks as an
unstructured grid of vertex cells (meshio reads no empty grid, hence no twin before the first
crack).  :func:`write_crack_csv` writes ``cracks.csv`` at the end of a run;
:func:`crack_summary` gives the counts by mode and the histogram of normals.
Imports numpy only (and the atomic writers).
"""

from __future__ import annotations

import base64

import math
from pathlib import Path

import numpy as np

from sdec_cli import portable

TENSION, SHEAR = 1, 2
MODE_NAMES = {TENSION: "tension", SHEAR: "shear"}
ANGLE_BINS = (0, 15, 30, 45, 60, 75, 90)  # degrees between the crack normal and the load axis
Z_AXIS = (0.0, 0.0, 1.0)


def load_axis(programme) -> tuple:
    """The axis crack normals are measured against: the programme's ``load_axis`` (the
    Brazilian test's is x), z otherwise."""
    return getattr(programme, "load_axis", Z_AXIS)


CSV_COLUMNS = ("step", "time_s", "x_m", "y_m", "z_m", "normal_x", "normal_y", "normal_z",
               "disc_radius_m", "mode", "element_a", "element_b", "angle_to_axis_deg")


def crack_table(sim, axis=Z_AXIS) -> dict:
    """Arrays of every broken (breakable) link, in rupture order."""
    st = sim.state
    lk, e = st.links, st.elements
    idx = np.flatnonzero((lk.broken_step >= 0) & lk.breakable)
    idx = idx[np.argsort(lk.broken_step[idx], kind="stable")]
    a, b = lk.i[idx], lk.j[idx]
    d = e.pos0[b] - e.pos0[a]
    n = d / np.linalg.norm(d, axis=1)[:, None] if len(idx) else np.zeros((0, 3))
    where = e.pos0[a] + e.radius[a][:, None] * n
    ax = np.asarray(axis, float)
    ax = ax / portable.norm3(ax)
    cosang = np.clip(np.abs(n[:, 0] * ax[0] + n[:, 1] * ax[1] + n[:, 2] * ax[2]), 0.0, 1.0)
    return {"step": lk.broken_step[idx], "time_s": lk.broken_step[idx] * sim.dt,
            "position": where, "normal": n, "disc_radius_m": np.sqrt(lk.area[idx] / math.pi),
            "mode": lk.rupture_mode[idx].astype(np.int32), "element_a": a.astype(np.int32),
            "element_b": b.astype(np.int32),
            "angle_to_axis_deg": np.array([math.degrees(portable.acos_(c)) for c in cosang.tolist()],
                                          dtype=np.float64)}


def crack_summary(sim, axis=Z_AXIS) -> dict:
    """Counts by mode and the histogram of crack normals against the load axis: a crack
    across the axis (tension) has normals near 0 degrees; axial splitting near 90."""
    t = crack_table(sim, axis)
    hist, _ = np.histogram(t["angle_to_axis_deg"], bins=ANGLE_BINS)
    return {"cracks": int(len(t["step"])),
            "cracks_tension": int(np.sum(t["mode"] == TENSION)),
            "cracks_shear": int(np.sum(t["mode"] == SHEAR)),
            "normal_angle_bins_deg": list(ANGLE_BINS),
            "normal_angle_counts": [int(k) for k in hist]}


def write_crack_csv(path: Path, sim, axis=Z_AXIS) -> None:
    from sdec_cli.io.writers import write_text_atomic

    t = crack_table(sim, axis)
    lines = [",".join(CSV_COLUMNS)]
    for k in range(len(t["step"])):
        p, n = t["position"][k], t["normal"][k]
        lines.append(",".join([str(int(t["step"][k])), repr(float(t["time_s"][k])),
                               *(repr(float(v)) for v in p), *(repr(float(v)) for v in n),
                               repr(float(t["disc_radius_m"][k])),
                               MODE_NAMES.get(int(t["mode"][k]), "?"),
                               str(int(t["element_a"][k])), str(int(t["element_b"][k])),
                               f"{float(t['angle_to_axis_deg'][k]):.3f}"]))
    write_text_atomic(path, "\n".join(lines) + "\n")


def _binary(values: np.ndarray) -> str:
    """VTK XML inline binary: base64 of a UInt32 byte count followed by the little-endian
    values (the header_type of the file is UInt32, its default)."""
    raw = np.ascontiguousarray(values).astype(values.dtype.newbyteorder("<")).tobytes()
    return base64.b64encode(np.uint32(len(raw)).astype("<u4").tobytes() + raw).decode("ascii")


_KINDS = {"i": "Int32", "u": "Int32", "f": "Float64"}
_DTYPES = {"Int32": np.int32, "UInt8": np.uint8, "Float64": np.float64}


def _array(name: str, values: np.ndarray, comps: int = 1, kind: str | None = None) -> str:
    kind = kind or _KINDS[np.asarray(values).dtype.kind]
    values = np.asarray(values, _DTYPES[kind])
    comps = f' NumberOfComponents="{comps}"' if comps > 1 else ""  # meshio: 1-D scalars
    return (f'<DataArray type="{kind}" Name="{name}"{comps} '
            f'format="binary">{_binary(np.ravel(values))}</DataArray>')


def _point_data(t: dict) -> str:
    """The crack attributes as VTK XML point data (one point per crack)."""
    return "".join([_array("normal", t["normal"].astype(float), 3),
                    _array("disc_radius", t["disc_radius_m"].astype(float)),
                    _array("time", t["time_s"].astype(float)),
                    _array("step", t["step"].astype(np.int32)),
                    _array("mode", t["mode"]),
                    _array("element_a", t["element_a"]), _array("element_b", t["element_b"]),
                    _array("angle_to_axis", t["angle_to_axis_deg"].astype(float))])


def _vtk_file(kind: str, piece: str) -> str:
    return ('<?xml version="1.0"?>\n'
            f'<VTKFile type="{kind}" version="0.1" byte_order="LittleEndian">\n'
            f'<{kind}>\n{piece}</{kind}>\n</VTKFile>\n')


def vtp_text(t: dict) -> str:
    """VTK XML polydata (ParaView, VTK): one vertex per crack with its attributes as point
    data."""
    n = len(t["step"])
    ids = np.arange(n, dtype=np.int32)
    return _vtk_file("PolyData",
                     f'<Piece NumberOfPoints="{n}" NumberOfVerts="{n}" NumberOfLines="0" '
                     'NumberOfStrips="0" NumberOfPolys="0">\n'
                     f'<PointData Normals="normal" Scalars="mode">{_point_data(t)}</PointData>\n'
                     f'<Points>{_array("Points", t["position"].astype(float), 3)}</Points>\n'
                     f'<Verts>{_array("connectivity", ids)}{_array("offsets", ids + 1)}'
                     '</Verts>\n</Piece>\n')


def vtu_text(t: dict) -> str:
    """The same cracks as a VTK XML unstructured grid of vertex cells (VTK type 1), the twin
    of :func:`vtp_text` that meshio reads too (meshio has no polydata reader)."""
    n = len(t["step"])
    ids = np.arange(n, dtype=np.int32)
    cells = (_array("connectivity", ids) + _array("offsets", ids + 1)
             + _array("types", np.ones(n), kind="UInt8"))
    return _vtk_file("UnstructuredGrid",
                     f'<Piece NumberOfPoints="{n}" NumberOfCells="{n}">\n'
                     f'<PointData Normals="normal" Scalars="mode">{_point_data(t)}</PointData>\n'
                     f'<Points>{_array("Points", t["position"].astype(float), 3)}</Points>\n'
                     f'<Cells>{cells}</Cells>\n</Piece>\n')


class CrackWriter:
    """snapshots/cracks_<step>.vtp at every snapshot, its twin cracks_<step>.vtu (the same
    cracks, for meshio; from the first crack on) and cracks.pvd over the .vtp files
    (rewritten atomically); on a resume, the entries and files after the checkpoint's step
    are dropped."""

    def __init__(self, out: Path, resume_step: int | None = None, provenance: str = ""):
        from sdec_cli.io.writers import Collection

        self.out = Path(out)
        self.dir = self.out / "snapshots"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.pvd = Collection(self.out / "cracks.pvd", provenance)
        if resume_step is None:
            return
        self.pvd.reopen(resume_step, lambda f: _step_of(f) if _step_of(f) >= 0 else None)
        for p in self.dir.glob("cracks_*.vt[pu]"):  # written after the checkpoint
            if _step_of(p.name) > resume_step:
                p.unlink(missing_ok=True)

    @property
    def entries(self) -> list[tuple[float, str]]:
        """(time, file) of every crack snapshot in cracks.pvd."""
        return [(t, f) for _, t, f in self.pvd.entries]

    def write(self, sim, programme=None) -> None:
        from sdec_cli.io.writers import write_text_atomic

        table = crack_table(sim, load_axis(programme))
        name = f"snapshots/cracks_{sim.step:08d}.vtp"
        write_text_atomic(self.out / name, vtp_text(table))
        if len(table["step"]):  # meshio reads no empty grid: no twin before the first crack
            write_text_atomic(self.out / name.replace(".vtp", ".vtu"), vtu_text(table))
        self.pvd.put(sim.step, sim.time, name)


def _step_of(name: str) -> int:
    """The step in a crack file's name (``cracks_<step>.vtp``); -1 for another name."""
    tail = Path(name).stem.rsplit("_", 1)[-1]
    return int(tail) if tail.isdigit() else -1
