"""A packing's files: ``packing.h5`` (HDF5, no pickle, a sha256 of its content; on every read
the shapes and sizes are checked before any array is read, the checksum after, and the overlaps
measured again against the file's own quality report), the VTU view (meshio) and the radius
histogram (CSV)."""

from __future__ import annotations

import numpy as np

from sdec_cli.kernels import grow
from sdec_cli import portable
from sdec_cli.errors import DeckError, Problem
from sdec_cli.specimen.geometry import MAX_ELEMENTS, Packing
from sdec_cli.specimen.quality import overlaps
from sdec_cli.state import SPECIMEN

FORMAT_NAME = "sdec-packing"
FORMAT_VERSION = 2  # 2: the file carries a sha256 of its content

_FILE_KEY = "specimen.packing_file"


def _digest(arrays: dict, seed, specimen: dict, quality: dict) -> str:
    from sdec_cli.io.integrity import content_digest

    return content_digest(arrays, {"seed": seed, "specimen": specimen, "quality": quality})


def write_packing_h5(path, packing: Packing) -> None:
    """HDF5: datasets pos, radius, group, histogram; attributes format, version, seed, sha256
    (of the datasets, the seed and both dicts); groups ``specimen`` and ``quality`` holding
    their dicts as attributes."""
    import h5py

    from sdec_cli.io.integrity import CHECKSUM_ATTR, plain

    arrays = {"pos": np.asarray(packing.pos, dtype=np.float64),
              "radius": np.asarray(packing.radius, dtype=np.float64),
              "group": np.asarray(packing.group, dtype=np.int8),
              "histogram": np.asarray(packing.histogram, dtype=np.float64).reshape(-1, 3)}
    with h5py.File(path, "w") as f:
        f.attrs["format"] = FORMAT_NAME
        f.attrs["version"] = FORMAT_VERSION
        f.attrs["seed"] = int(packing.seed)
        for name, a in arrays.items():
            f.create_dataset(name, data=a)
        meta = {}
        for name, d in (("specimen", packing.specimen), ("quality", packing.quality)):
            g = f.create_group(name)
            for k, v in d.items():
                if v is not None:
                    g.attrs[k] = v
            meta[name] = {k: plain(v) for k, v in g.attrs.items()}  # as a reader sees them
        f.attrs[CHECKSUM_ATTR] = _digest(arrays, int(packing.seed), meta["specimen"],
                                         meta["quality"])


_SHAPES = {"pos": "(n, 3)", "radius": "(n,)", "group": "(n,)", "histogram": "(nbins, 3)"}


def read_packing_h5(path) -> Packing:
    """Read a packing written by :func:`write_packing_h5`; DeckError naming
    ``specimen.packing_file`` if the file is not one, is damaged or fails its checksum.
    Shapes and declared sizes are checked before any array is read."""
    import h5py

    from sdec_cli.io.integrity import CHECKSUM_ATTR, oversized_dataset, plain

    def bad(msg):
        return DeckError(Problem(_FILE_KEY, f"{path}: {msg}"))

    try:
        f = h5py.File(path, "r")
    except FileNotFoundError:
        raise bad("no such file") from None
    except OSError as e:
        raise bad(f"not a readable HDF5 file ({e}); expected a packing written by sdec") from None
    try:
        with f:
            missing = [k for k in _SHAPES if k not in f or not isinstance(f[k], h5py.Dataset)]
            if set(missing) - {"histogram"}:
                raise bad(f"missing dataset(s) {', '.join(missing)}; expected pos (n, 3), "
                          "radius (n,), group (n,), histogram (nbins, 3)")
            shapes = {k: f[k].shape if k in f else (0, 3) for k in _SHAPES}
            n = shapes["pos"][0] if len(shapes["pos"]) == 2 else -1
            want = {"pos": (n, 3), "radius": (n,), "group": (n,)}
            for k, shape in want.items():
                if shapes[k] != shape:
                    raise bad(f"dataset {k} has shape {shapes[k]}; expected {_SHAPES[k]}"
                              + (f" with n = {n}" if n >= 0 and k != "pos" else ""))
            if len(shapes["histogram"]) != 2 or shapes["histogram"][1] != 3:
                raise bad(f"dataset histogram has shape {shapes['histogram']}; expected (nbins, 3)")
            for k in _SHAPES:
                if k in f and f[k].dtype.kind not in "iuf":
                    raise bad(f"dataset {k} holds {f[k].dtype}; expected numbers")
            oversized = oversized_dataset(f, path)
            if oversized:
                raise bad(oversized)
            version = plain(f.attrs.get("version", 0))
            if plain(f.attrs.get("format", "")) != FORMAT_NAME or CHECKSUM_ATTR not in f.attrs:
                raise bad(f"packing format {version} without a checksum (written by an older "
                          f"sdec or not by sdec); this sdec reads format {FORMAT_VERSION}: "
                          "write it again with `sdec pack`")
            stored = plain(f.attrs[CHECKSUM_ATTR])
            raw = {"pos": np.asarray(f["pos"][()], dtype=np.float64),
                   "radius": np.asarray(f["radius"][()], dtype=np.float64),
                   "group": np.asarray(f["group"][()]),
                   "histogram": np.asarray(f["histogram"][()], dtype=np.float64)
                   if "histogram" in f else np.zeros((0, 3))}
            seed = plain(f.attrs.get("seed", 0))
            specimen = {k: plain(v) for k, v in f["specimen"].attrs.items()} if "specimen" in f else {}
            quality = {k: plain(v) for k, v in f["quality"].attrs.items()} if "quality" in f else {}
    except (OSError, ValueError, TypeError, KeyError, RuntimeError) as e:
        raise bad(f"damaged HDF5 file ({e}); expected a packing written by sdec") from None
    if raw["group"].dtype != np.int8 or stored != _digest(raw, seed, specimen, quality):
        raise bad("corrupt: its checksum does not match its content; write it again with "
                  "`sdec pack`")
    pos, radius, group_raw, hist = raw["pos"], raw["radius"], raw["group"], raw["histogram"]
    if not np.isin(group_raw, (0, 1, 2)).all():
        raise bad("dataset group must hold integers 0 (specimen), 1 (bottom platen), 2 (top platen)")
    if not (np.isfinite(pos).all() and np.isfinite(radius).all() and (radius > 0).all()):
        raise bad("positions and radii must be finite, radii > 0")
    overlap = _overlap_beyond_report(pos, radius, group_raw, quality)
    if overlap:
        raise bad(overlap)
    return Packing(pos=pos, radius=radius, group=group_raw.astype(np.int8), seed=int(seed),
                   specimen=specimen, quality=quality, histogram=hist)


def _overlap_beyond_report(pos, radius, group, quality: dict) -> str:
    """What overlaps more than the packing's own quality report says (``overlap_max_rel``,
    in mean specimen radii; no report: none allowed); "" when the report holds."""
    sel = np.asarray(group) == SPECIMEN
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    if not sel.any() or len(radius) > MAX_ELEMENTS or not np.isfinite(np.ptp(pos, axis=0)).all():
        return ""  # no specimen, or out of every scale: told by the geometry checks
    radius = np.ascontiguousarray(radius, dtype=np.float64)
    with grow.threads_for(len(radius)):
        ov, pi, pj = overlaps(pos, radius, sel)
    if not ov.size:
        return ""
    rmean = float(radius[sel].mean())
    reported = quality.get("overlap_max_rel", 0.0)
    reported = float(reported) if isinstance(reported, (int, float)) else 0.0
    k = int(np.argmax(ov))
    worst = float(ov[k]) / rmean
    if worst <= reported * (1.0 + 1e-9) + 1e-12:
        return ""
    return (f"elements {int(pi[k])} and {int(pj[k])} overlap by {worst:.3g} mean radii "
            f"({ov.size} overlapping pair(s)), but its quality report says overlap_max_rel = "
            f"{reported:.3g}; expected overlaps within the packing's own report: write it "
            "again with `sdec pack`")


def write_packing_vtu(path, packing: Packing) -> None:
    """VTU of the elements as points (vertex cells) with radius, group and id."""
    import meshio

    n = len(packing.radius)
    mesh = meshio.Mesh(
        points=np.asarray(packing.pos, dtype=np.float64),
        cells=[("vertex", np.arange(n, dtype=np.int64).reshape(-1, 1))],
        point_data={
            "radius": np.asarray(packing.radius, dtype=np.float64),
            "group": np.asarray(packing.group, dtype=np.int32),
            "id": np.arange(n, dtype=np.int64),
        },
    )
    meshio.write(str(path), mesh, file_format="vtu")


def write_histogram_csv(path, packing: Packing) -> None:
    """Radius histogram of the specimen elements: number and volume fraction per bin."""
    h = np.asarray(packing.histogram, dtype=np.float64).reshape(-1, 3)
    r = np.asarray(packing.radius)[np.asarray(packing.group) == SPECIMEN]
    vol = portable.cube(r)
    total = float(vol.sum()) or 1.0
    lines = ["radius_lower_m,radius_upper_m,count,volume_fraction"]
    for k, (lo, hi, c) in enumerate(h):
        last = k == len(h) - 1
        m = (r >= lo) & ((r <= hi) if last else (r < hi))
        lines.append(f"{lo:.9e},{hi:.9e},{int(c)},{float(vol[m].sum()) / total:.6f}")
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(lines) + "\n")
