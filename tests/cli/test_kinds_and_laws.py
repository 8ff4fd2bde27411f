"""Element kinds and link law ids: in the state, checkpointed (state format 5), checked on
resume; a checkpoint of format 4 (without them) is refused with a reason."""

from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from sdec_cli.kernels import integrate
from sdec_cli.cli import cli
from sdec_cli.state import (STATE_FORMAT, KINDS, LAW_PARAMETERS, LAWS, LINK_PARAMETERS, Links,
                            UNIFORM_PARAMETERS, link_parameter_arrays, uniform_parameters)
from sdec_cli.io.writers import read_state_h5, write_state_h5

TINY = str(Path(__file__).resolve().parents[2] / "decks" / "tiny.toml")
ARGS = ["--set", "run.checkpoint_every=200", "--set", "run.max_steps=200", "--quiet"]


def cli_run(args):
    return CliRunner().invoke(cli, args, catch_exceptions=False)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    out = tmp_path_factory.mktemp("kinds") / "run"
    r = cli_run(["run", TINY, "-o", str(out)] + ARGS)
    assert r.exit_code == 0, r.output
    return out, read_state_h5(out / "state.h5")


def _resume_with(tmp_path, checkpoint, change):
    """A copy of the run folder whose state.h5 is changed (and its checksum made again),
    resumed; returns the result and whether any file of the folder changed."""
    src, (arrays, attrs) = checkpoint
    out = tmp_path / "run"
    out.mkdir()
    for p in src.iterdir():
        if p.is_file():
            (out / p.name).write_bytes(p.read_bytes())
    arrays, attrs = {k: v.copy() for k, v in arrays.items()}, dict(attrs)
    change(arrays, attrs)
    write_state_h5(out / "state.h5", arrays, attrs)
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    r = cli_run(["run", TINY, "-o", str(out), "--resume", "--set", "run.max_steps=400"]
                + ARGS[:2] + ["--quiet"])
    return r, before != {p.name: p.stat().st_mtime_ns for p in out.iterdir()}


def test_every_element_is_concrete_and_every_link_of_the_papers_law(checkpoint):
    _, (arrays, attrs) = checkpoint
    assert attrs["state_format"] >= 5  # 6 since the rotations (test_rotations_resume.py)
    kind, law = arrays["elements/kind"], arrays["links/law_id"]
    assert kind.dtype == np.int8 and law.dtype == np.int8
    assert len(kind) == len(arrays["elements/radius"]) and len(law) == len(arrays["links/i"])
    assert not kind.any() and not law.any()  # concrete = 0, the paper's law = 0
    assert KINDS[0] == "concrete" and LAWS[0] == "paper"


@pytest.mark.parametrize("name, code", [("links/law_id", len(LAWS)),
                                        ("elements/kind", len(KINDS)),
                                        ("links/law_id", -1)])
def test_an_unknown_law_id_or_element_kind_is_refused(tmp_path, checkpoint, name, code):
    def change(arrays, attrs):
        arrays[name][3] = code

    r, touched = _resume_with(tmp_path, checkpoint, change)
    assert r.exit_code == 2, r.output
    assert f"{name} holds codes outside 0..{len(LAWS if 'law' in name else KINDS) - 1}" in r.output
    assert f"({code} at index 3)" in r.output and "Traceback" not in r.output
    assert not touched


def test_a_checkpoint_of_state_format_4_is_refused(tmp_path, checkpoint):
    """Format 4 had no element kinds and no law ids."""
    def change(arrays, attrs):
        attrs["state_format"] = 4
        del arrays["elements/kind"], arrays["links/law_id"]

    r, touched = _resume_with(tmp_path, checkpoint, change)
    assert r.exit_code == 2, r.output
    assert "state format 4" in r.output and f"reads format {STATE_FORMAT} only" in r.output
    assert not touched


def test_the_kernel_tuples_come_from_the_declarations():
    assert integrate.LinkArrays._fields == tuple(f.name for f in fields(Links))
    assert {p.name for p in LINK_PARAMETERS} <= set(integrate.LinkArrays._fields)
    assert {p.name for p in UNIFORM_PARAMETERS} <= set(integrate.Law._fields)
    assert len({p.name for p in LAW_PARAMETERS}) == len(LAW_PARAMETERS)
    assert all(p.checkpoint in ("fixed", "deck") for p in LAW_PARAMETERS)
    a = link_parameter_arrays(4, tensile=1.0, cohesion=np.arange(4.0), beta=0.5)
    assert a["law_id"].dtype == np.int8 and not a["law_id"].any() and a["breakable"].all()
    assert a["cohesion"].tolist() == [0.0, 1.0, 2.0, 3.0] and a["tensile"].flags.writeable
    with pytest.raises(TypeError, match="tensile"):
        link_parameter_arrays(4, cohesion=1.0, beta=0.5)
    law = uniform_parameters(kappa=1, xi=0.2, tan_i=0.1, tan_c=0.5)
    assert law.alpha == 1.0 and law.g_shear == 0.0 and type(law.kappa) is float
