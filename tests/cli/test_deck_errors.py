"""Each class of deck error: a bad deck, the message it must give, exit code 2, nothing written."""

from pathlib import Path

import pytest
from click.testing import CliRunner

from sdec_cli.cli import cli

GOOD = """
[specimen]
diameter = 0.008
height = 0.012
radius_min = 0.3e-3
radius_max = 0.7e-3
elements = 300
compacity = 0.56
"""


def run(args, cwd=None):
    return CliRunner().invoke(cli, args, catch_exceptions=False)


def deck(tmp_path: Path, text: str, name="deck.toml") -> str:
    p = tmp_path / name
    p.write_text(text)
    return str(p)


CASES = [
    # (deck text appended to GOOD or replacing it, expected fragments of the message)
    ("[material]\ntensile_strenght = 6e6\n",
     ["material.tensile_strenght", "unknown key", 'did you mean "tensile_strength"']),
    ("[materail]\n", ["materail", "unknown key", 'did you mean "material"']),
    ("[material]\nyoung_modulus = \"30 GPa\"\n",
     ["material.young_modulus", '"30 GPa" is not a number', "[Pa]"]),
    ("[run]\nmax_steps = 1.5\n", ["run.max_steps", "1.5 is not an integer"]),
    ("[output]\nsnapshot_links = 1\n", ["output.snapshot_links", "not true or false"]),
    ("[material]\ninteraction_range = 0.9\n", ["material.interaction_range", ">= 1", "0.9"]),
    ("[material]\npoisson_ratio = 0.45\n", ["material.poisson_ratio", "< 0.4", "0.45"]),
    ("[material]\npoisson_ratio = -1.0\n", ["material.poisson_ratio", "> -1"]),
    ("[material]\ntensile_strength = 0\n", ["material.tensile_strength", "> 0", "[Pa]"]),
    ("[material]\ncohesion = -3e6\n", ["material.cohesion", "> 0"]),
    ("[material]\ninternal_friction = 90\n", ["material.internal_friction", "< 90", "[deg]"]),
    ("[material]\ncontact_friction = -1\n", ["material.contact_friction", ">= 0"]),
    ("[material]\nsoftening_factor = -0.5\n", ["material.softening_factor", ">= 0"]),
    ("[material]\nunloading_factor = 0.5\n", ["material.unloading_factor", ">= 1"]),
    ("[material]\nstiffness_law = \"affin\"\n",
     ["material.stiffness_law", 'one of "paper", "affine"', 'did you mean "affine"']),
    ("[run]\ntimestep_safety = 1.5\n", ["run.timestep_safety", "<= 1", "1.5"]),
    ("[run]\ntimestep_safety = 0\n", ["run.timestep_safety", "> 0"]),
    ("[loading]\nstrain_rate = -1e-5\n", ["loading.strain_rate", "must be > 0 and <= 1e+06 [1/s], got -1e-05"]),
    ("[loading]\nprogramme = \"shear\"\n", ["loading.programme", "one of"]),
    ("[material]\ndensity = nan\n", ["material.density", "not a finite number"]),
]

REPLACING = [
    (GOOD.replace("radius_min = 0.3e-3", "radius_min = 0.0"), ["specimen.radius_min", ">= 1e-06"]),
    (GOOD.replace("radius_min = 0.3e-3", "radius_min = 0.9e-3"),
     ["specimen.radius_min", "must be <= specimen.radius_max"]),
    (GOOD.replace("compacity = 0.56", "compacity = 0.8"), ["specimen.compacity", "<= 0.74"]),
    (GOOD.replace("radius_max = 0.7e-3", "radius_max = 5e-3"),
     ["specimen.radius_max", "does not fit"]),
    (GOOD + "width = 0.01\n", ["specimen.width", 'applies only to shape = "box"']),
    (GOOD.replace("diameter = 0.008", 'shape = "box"\nwidth = 0.01'),
     ["specimen.depth", 'is required for shape = "box"']),
    (GOOD + 'packing_file = "nowhere.h5"\n', ["specimen.packing_file", "does not exist"]),
    (GOOD + "elements = 5\n", ["TOML syntax error", "line 9"]),
    ("[specimen\n", ["TOML syntax error", "line 1", "column"]),
]


@pytest.mark.parametrize("extra,fragments", CASES)
def test_bad_key_values(tmp_path, extra, fragments):
    path = deck(tmp_path, GOOD + extra)
    r = run(["check", "--no-build", path])
    assert r.exit_code == 2, r.output
    for frag in fragments:
        assert frag in r.output, (frag, r.output)
    assert path in r.output  # the file is named
    assert "Traceback" not in r.output


@pytest.mark.parametrize("text,fragments", REPLACING)
def test_bad_decks(tmp_path, text, fragments):
    path = deck(tmp_path, text)
    r = run(["check", "--no-build", path])
    assert r.exit_code == 2, r.output
    for frag in fragments:
        assert frag in r.output, (frag, r.output)
    assert "Traceback" not in r.output


def test_all_problems_reported_at_once(tmp_path):
    path = deck(tmp_path, GOOD + "[material]\npoisson_ratio = 0.5\ncohesion = 0\nfoo = 1\n"
                "[loading]\nstrain_rate = 0\n")
    r = run(["check", "--no-build", path])
    assert r.exit_code == 2
    for key in ("material.poisson_ratio", "material.cohesion", "material.foo",
                "loading.strain_rate"):
        assert key in r.output


def test_empty_binary_missing_and_folder(tmp_path):
    empty = deck(tmp_path, "   \n", "empty.toml")
    r = run(["check", empty])
    assert r.exit_code == 2 and "empty" in r.output
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\x00\x01\x02\xff")
    r = run(["check", str(binary)])
    assert r.exit_code == 2 and "binary" in r.output
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b'title = "b\xe9ton"\n')
    r = run(["check", str(latin)])
    assert r.exit_code == 2 and "UTF-8" in r.output
    r = run(["check", str(tmp_path / "missing.toml")])
    assert r.exit_code == 2 and "does not exist" in r.output
    r = run(["check", str(tmp_path)])
    assert r.exit_code == 2


def test_set_overrides_go_through_the_schema(tmp_path):
    path = deck(tmp_path, GOOD)
    r = run(["check", "--no-build", path, "--set", "material.tensile_strength=6e6",
             "--set", "loading.programme=tension"])
    assert r.exit_code == 0, r.output
    assert "tensile_strength = 6000000.0" in r.output and 'programme = "tension"' in r.output
    r = run(["check", "--no-build", path, "--set", "material.tensile_strength=-1"])
    assert r.exit_code == 2 and "--set: material.tensile_strength" in r.output  # not the file
    r = run(["check", "--no-build", path, "--set", "material.young_modulus=abc"])
    assert r.exit_code == 2 and '--set: material.young_modulus: "abc"' in r.output, r.output
    r = run(["check", "--no-build", path, "--set", "material.tensile_strenght=6e6"])
    assert r.exit_code == 2 and 'did you mean "tensile_strength"' in r.output
    r = run(["check", "--no-build", path, "--set", "materials.cohesion=1"])
    assert r.exit_code == 2 and 'did you mean "material"' in r.output
    r = run(["check", "--no-build", path, "--set", "material.cohesion"])
    assert r.exit_code == 2 and "KEY=VALUE" in r.output
    # never evaluated as code
    r = run(["check", "--no-build", path, "--set", "material.cohesion=__import__('os')"])
    assert r.exit_code == 2 and "not a TOML value" in r.output


def test_set_of_a_whole_table_merges(tmp_path):
    """`--set 'material={...}'` changes the keys it names, never resets the others."""
    import tomllib

    path = deck(tmp_path, GOOD + "[material]\ntensile_strength = 5e6\ncohesion = 9e6\n")
    r = run(["check", "--no-build", path, "--set", "material={young_modulus=3.1e10}"])
    assert r.exit_code == 0, r.output
    resolved = tomllib.loads(r.output.split("# resolved deck", 1)[1].rsplit("deck OK", 1)[0])
    mat = resolved["material"]
    assert (mat["young_modulus"], mat["tensile_strength"], mat["cohesion"]) == (3.1e10, 5e6, 9e6)
    assert resolved["specimen"]["elements"] == 300
    r = run(["check", "--no-build", path, "--set", "specimen={elements=400}"])
    assert r.exit_code == 0 and "diameter = 0.008" in r.output and "elements = 400" in r.output
    r = run(["check", "--no-build", path, "--set", "material={young_modulus=1}"])
    assert r.exit_code == 2 and "--set: material.young_modulus" in r.output, r.output


def test_bad_deck_writes_nothing(tmp_path):
    path = deck(tmp_path, GOOD + "[material]\ncohesion = 0\n")
    out = tmp_path / "run"
    r = run(["run", path, "-o", str(out)])
    assert r.exit_code == 2
    assert not out.exists()


def test_existing_output_folder_refused(tmp_path):
    path = deck(tmp_path, GOOD)
    out = tmp_path / "run"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    r = run(["run", path, "-o", str(out)])
    assert r.exit_code == 2 and "--force" in r.output
    assert (out / "keep.txt").read_text() == "x"


HOPKINSON = GOOD + '[loading]\nprogramme = "hopkinson"\nduration = 2e-5\n'
HOPKINSON_INPUT_ERRORS = [
    # (extra [loading] lines, velocity CSV text or None, key named, fragment of the message)
    ('velocity_file = "v.csv"\n', "time_s,v_input_m_per_s\n0,0\n1e-4,1\n",
     "loading.velocity_file", "missing column(s) v_output_m_per_s"),
    ('velocity_file = "v.csv"\n', "time_s,v_input_m_per_s,v_output_m_per_s\n0,x,0\n1e-4,1,0\n",
     "loading.velocity_file", "'x' is not a number"),
    ('velocity_file = "v.csv"\n', "time_s,v_input_m_per_s,v_output_m_per_s\n0,0,0\n",
     "loading.velocity_file", "expected at least 2"),
    ('velocity_file = "v.csv"\n',
     "time_s,v_input_m_per_s,v_output_m_per_s\n0,0,0\n2e-5,1,0\n1e-5,1,0\n1e-4,1,0\n",
     "loading.velocity_file", "must increase strictly"),
    ('velocity_file = "v.csv"\n', "time_s,v_input_m_per_s,v_output_m_per_s\n0,0,0\n1e-5,1,0\n",
     "loading.velocity_file", "shorter than the run"),
    ('bars = true\nincident_strain_file = "v.csv"\n', "time_s,strain\n0,0\n1e-4,1e-4\n",
     "loading.incident_strain_file", "missing column(s) incident_strain"),
    ('bars = true\nvelocity_file = "v.csv"\n',
     "time_s,v_input_m_per_s,v_output_m_per_s\n0,0,0\n1e-4,1,0\n",
     "loading.velocity_file", "loading.bars = true"),
    ("pulse_rise_time = 1e-5\npulse_duration = 1.5e-5\n", None,
     "loading.pulse_duration", "shorter than rise + fall"),
]


@pytest.mark.parametrize("extra,csv_text,key,fragment", HOPKINSON_INPUT_ERRORS)
def test_hopkinson_input_errors_exit_2(tmp_path, extra, csv_text, key, fragment):
    if csv_text is not None:
        (tmp_path / "v.csv").write_text(csv_text)
    path = deck(tmp_path, HOPKINSON + extra)
    out = tmp_path / "run"
    r = run(["run", path, "-o", str(out), "-q"])
    assert r.exit_code == 2, r.output
    assert key in r.output and fragment in r.output, r.output
    assert "Traceback" not in r.output


def test_hopkinson_input_error_writes_nothing(tmp_path):
    (tmp_path / "v.csv").write_text("time_s,v_input_m_per_s,v_output_m_per_s\n0,0,0\n")
    path = deck(tmp_path, HOPKINSON + 'velocity_file = "v.csv"\n')
    out = tmp_path / "run"
    r = run(["run", path, "-o", str(out), "-q"])
    assert r.exit_code == 2
    assert not out.exists()


def test_usage_errors_exit_2(tmp_path):
    r = run(["new", "shear"])
    assert r.exit_code == 2
    r = run(["frobnicate"])
    assert r.exit_code == 2
