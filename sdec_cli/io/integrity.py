"""Checksums of the HDF5 files sdec reads back (``packing.h5``, ``state.h5``) and the limits
checked before a file's arrays are loaded.

A file is trusted only when its stored sha256 matches its content: a flipped bit, a truncated
copy or a hand-edited array is refused instead of silently run.  Before anything is read, every
dataset's declared size is compared with the size of the file, so a small file that declares a
huge array is refused without allocating it.

Imports nothing of sdec but the errors: used by the writers, the packing and the runner.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

CHECKSUM_ATTR = "sha256"
# a dataset stored without compression cannot hold more bytes than its file; compressed ones
# (never written by sdec, but accepted) may expand by at most this factor
MAX_EXPANSION = 64


def plain(value: Any) -> Any:
    """An HDF5 attribute value as a Python value (numpy scalars, arrays and bytes converted)."""
    if isinstance(value, bytes):
        return value.decode("utf-8", errors="replace")
    if isinstance(value, np.ndarray):
        return [plain(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        return value.item()
    return value


def content_digest(arrays: Mapping[str, Any], meta: Any) -> str:
    """sha256 over every array (name, dtype, shape, bytes, in name order) and ``meta`` (JSON)."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(json.dumps([name, a.dtype.str, list(a.shape)]).encode())
        h.update(a.tobytes())
    h.update(json.dumps(meta, sort_keys=True, default=repr).encode())
    return h.hexdigest()


def oversized_dataset(h5file, path: os.PathLike | str) -> str:
    """A description of the first dataset of an open h5py file whose declared size cannot be
    in the file (checked before reading it); empty when all are plausible."""
    import h5py

    size = max(os.path.getsize(path), 1)
    found = []

    def visit(name, obj):
        if found or not isinstance(obj, h5py.Dataset):
            return
        declared = int(np.prod(obj.shape, dtype=np.float64)) * obj.dtype.itemsize
        limit = size * (MAX_EXPANSION if obj.compression else 1)
        if declared > limit:
            found.append(f"dataset {name} declares shape {obj.shape} ({declared:.3g} bytes) "
                         f"but the file holds {size} bytes")

    h5file.visititems(visit)
    return found[0] if found else ""


def deck_digest(resolved: Mapping[str, Any], ignore: Iterable[tuple] = ()) -> str:
    """sha256 of a resolved deck, without ``sdec_version`` and the dotted keys in ``ignore``
    (the keys a resumed run may change)."""
    data = json.loads(json.dumps(resolved, default=str))
    data.pop("sdec_version", None)
    for dotted in ignore:
        node = data
        for part in dotted[:-1]:
            node = node.get(part, {}) if isinstance(node, dict) else {}
        if isinstance(node, dict):
            node.pop(dotted[-1], None)
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()
