"""A free-rotation run (material.rotations = "free") stopped by its step limit and resumed
gives the bits of the run made at once; its checkpoint carries the rotations."""

from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from sdec_cli.cli import cli
from sdec_cli.state import STATE_FORMAT

ROOT = Path(__file__).resolve().parents[2]
TINY = str(ROOT / "decks" / "tiny.toml")
ARGS = ["--set", "material.rotations=free", "--set", "run.checkpoint_every=300",
        "--set", "output.history_every=40", "--set", "output.snapshot_every=600",
        "--set", "loading.stop_post_peak=0", "--set", "loading.stop_strain=0.002", "--quiet"]


def cli_run(args):
    return CliRunner().invoke(cli, args, catch_exceptions=False)


def arrays(path):
    with h5py.File(path, "r") as f:
        out = {}
        f.visititems(lambda n, o: out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset)
                     else None)
        return out, {k: f.attrs[k] for k in ("step", "time", "history_rows", "state_format")}


@pytest.mark.slow
def test_a_free_rotation_run_resumes_to_the_bit(tmp_path):
    ref = tmp_path / "ref"
    r = cli_run(["run", TINY, "-o", str(ref)] + ARGS)
    assert r.exit_code == 0, r.output
    out = tmp_path / "cut"
    r = cli_run(["run", TINY, "-o", str(out), "--set", "run.max_steps=720"] + ARGS)
    assert r.exit_code == 0, r.output
    r = cli_run(["run", TINY, "-o", str(out), "--resume"] + ARGS)
    assert r.exit_code == 0, r.output
    assert (out / "history.csv").read_bytes() == (ref / "history.csv").read_bytes()
    a, aa = arrays(out / "state.h5")
    b, ba = arrays(ref / "state.h5")
    assert aa == ba and aa["state_format"] == STATE_FORMAT
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    n = len(a["elements/radius"])
    assert a["elements/angvel"].shape == (n, 3) and np.abs(a["elements/angvel"]).max() > 0
    assert a["links/mr"].shape == a["links/fs"].shape and np.abs(a["links/mr"]).max() > 0
    # the same folder resumed with the rotations blocked is another deck: refused, exit 2
    r = cli_run(["run", TINY, "-o", str(out), "--resume", "--set", "run.max_steps=100000"]
                + [x for x in ARGS if x != "material.rotations=free"][1:])
    assert r.exit_code == 2, r.output
