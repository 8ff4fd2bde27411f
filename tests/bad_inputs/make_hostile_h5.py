"""Regenerate the hostile packing files of this corpus: python tests/bad_inputs/make_hostile_h5.py

All derive from other_specimen.h5 (a packing of the 300-element tiny deck, diameter 0.008 m,
height 0.012 m)."""

from dataclasses import replace
from pathlib import Path

import h5py
import numpy as np

from sdec_cli.specimen.files import read_packing_h5, write_packing_h5

HERE = Path(__file__).resolve().parent
base = read_packing_h5(HERE / "other_specimen.h5")

(HERE / "packing_empty.h5").write_bytes(b"")
# an HDF5 file cut in the middle
(HERE / "packing_truncated.h5").write_bytes((HERE / "other_specimen.h5").read_bytes()[:3000])

# a few kilobytes declaring 10^11 elements (2.4 TB of positions)
with h5py.File(HERE / "packing_huge.h5", "w") as f:
    n = 10**11
    f.create_dataset("pos", shape=(n, 3), dtype="f8", chunks=(1024, 3))
    f.create_dataset("radius", shape=(n,), dtype="f8", chunks=(1024,))
    f.create_dataset("group", shape=(n,), dtype="i1", chunks=(1024,))
    f.attrs["format"] = "sdec-packing"

# one position changed after the checksum was computed
write_packing_h5(HERE / "packing_corrupt.h5", base)
with h5py.File(HERE / "packing_corrupt.h5", "r+") as f:
    f["pos"][5, 0] += 1e-4

# the layout of sdec before checksums (format 1)
write_packing_h5(HERE / "packing_old_format.h5", base)
with h5py.File(HERE / "packing_old_format.h5", "r+") as f:
    del f.attrs["sha256"]
    f.attrs["version"] = 1

# a valid file whose specimen element 0 sits outside the cylinder
pos = base.pos.copy()
pos[0] = (0.02, 0.0, 0.006)
write_packing_h5(HERE / "packing_outside.h5", replace(base, pos=pos))

# a valid file with radii of 1e-300 m
write_packing_h5(HERE / "packing_tiny_radii.h5", replace(base, radius=base.radius * 1e-300))

# a valid file of the specimen elements only: no platen element (groups 1 and 2)
spec = base.group == 0
write_packing_h5(HERE / "packing_no_platens.h5",
                 replace(base, pos=base.pos[spec], radius=base.radius[spec], group=base.group[spec]))

# a valid file whose specimen elements 0 and 1 sit 1 nm apart, its quality report (copied
# from the base packing) still saying overlap_max_rel = 0
pos = base.pos.copy()
pos[1] = pos[0] + (1e-9, 0.0, 0.0)
write_packing_h5(HERE / "packing_overlap.h5", replace(base, pos=pos))
