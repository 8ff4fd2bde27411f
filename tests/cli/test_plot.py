"""`sdec plot`: sigma-w under crack-opening control, batch figures in the run plots' units, and
every folder it cannot plot refused with exit 2, one message naming the file, no traceback and
the folder left as it was."""

import csv
import shutil
import tomllib
from pathlib import Path

import pytest
from click.testing import CliRunner

from sdec_cli.io import plot as plot_module
from sdec_cli.cli import cli

pytest.importorskip("matplotlib")

ROOT = Path(__file__).resolve().parents[2]
TINY = str(ROOT / "decks" / "tiny.toml")
GAUGE = ["--set", 'loading.programme="tension"', "--set", 'loading.control="gauge"',
         "--set", "loading.stop_post_peak=0.05", "--set", "loading.stop_strain=0.01",
         "--set", "output.snapshot_every=0"]


def sdec(args):
    # catch_exceptions=False: a traceback would fail the test rather than pass as exit 1
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="module")
def gauge_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("plot") / "gauge"
    r = sdec(["run", TINY, "-o", out, "-q", *GAUGE])
    assert r.exit_code == 0, r.output
    return out


@pytest.fixture
def axes_drawn(monkeypatch):
    """The axes of every figure `sdec plot` saves, by file name."""
    drawn = {}
    save = plot_module.save_figure

    def keep(fig, path):
        drawn[Path(path).name] = fig.axes[0]
        return save(fig, path)

    monkeypatch.setattr(plot_module, "save_figure", keep)
    return drawn


def history(run_dir: Path) -> dict:
    with open(run_dir / "history.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: [float(r[k]) for r in rows] for k in rows[0]}


# --------------------------------------------------------------------------------------------
# crack-opening control: sigma-w

def test_a_gauge_controlled_run_plots_sigma_w(gauge_run, tmp_path, axes_drawn):
    run_dir = tmp_path / "gauge"
    shutil.copytree(gauge_run, run_dir)
    r = sdec(["plot", run_dir])
    assert r.exit_code == 0, r.output
    assert str(run_dir / "sigma_w.png") in r.output.split()
    assert (run_dir / "sigma_w.png").read_bytes()[:4] == b"\x89PNG"
    ax = axes_drawn["sigma_w.png"]
    assert "crack opening" in ax.get_xlabel() and "[MPa]" in ax.get_ylabel()
    res = tomllib.loads((run_dir / "summary.toml").read_text())["result"]
    h = history(run_dir)
    # w = gauge opening - sigma L_g / E (the summary's definition), in um, against MPa
    before, after = ax.get_lines()[:2]
    w = list(before.get_xdata()) + list(after.get_xdata())[1:]
    sig = list(before.get_ydata()) + list(after.get_ydata())[1:]
    expect = [(g - s * res["gauge_length_m"] / res["young_modulus_Pa"]) * 1e6
              for g, s in zip(h["gauge_opening_m"], h["axial_stress_Pa"])]
    assert w == pytest.approx(expect, rel=1e-12, abs=1e-9)
    assert sig == pytest.approx([s / 1e6 for s in h["axial_stress_Pa"]])
    assert max(sig) == pytest.approx(res["peak_stress_Pa"] / 1e6)
    assert f"{res['sigma_w_area_J_per_m2']:.3g}" in after.get_label()


def test_a_platen_controlled_run_has_no_sigma_w(gauge_run, tmp_path):
    run_dir = tmp_path / "platen"
    shutil.copytree(gauge_run, run_dir)
    text = (run_dir / "summary.toml").read_text()
    (run_dir / "summary.toml").write_text(text.replace('control = "gauge"', 'control = "platen"'))
    r = sdec(["plot", run_dir])
    assert r.exit_code == 0, r.output
    assert not (run_dir / "sigma_w.png").exists()
    assert (run_dir / "stress_strain.png").is_file()


def test_without_its_summary_a_gauge_run_plots_the_gauge_opening(gauge_run, tmp_path, axes_drawn):
    run_dir = tmp_path / "running"
    shutil.copytree(gauge_run, run_dir)
    (run_dir / "summary.toml").unlink()  # as while it runs: the deck says gauge control
    r = sdec(["plot", run_dir])
    assert r.exit_code == 0, r.output
    ax = axes_drawn["sigma_w.png"]
    assert "gauge opening" in ax.get_xlabel()
    assert list(ax.get_lines()[0].get_xdata())[:3] == pytest.approx(
        [g * 1e6 for g in history(run_dir)["gauge_opening_m"][:3]])


# --------------------------------------------------------------------------------------------
# folders `sdec plot` cannot plot: exit 2, one message naming the file, nothing written

def drop_column(run_dir):
    rows = list(csv.reader(open(run_dir / "history.csv", newline="")))
    k = rows[0].index("radial_strain")
    with open(run_dir / "history.csv", "w", newline="") as f:
        csv.writer(f).writerows([r[:k] + r[k + 1:] for r in rows])
    return "history.csv", ["has no column radial_strain"]


def history_garbage(run_dir):
    text = (run_dir / "history.csv").read_text().splitlines()
    text[3] = ",".join(["#garbage!"] * len(text[0].split(",")))
    (run_dir / "history.csv").write_text("\n".join(text) + "\n")
    return "history.csv", ["line 4 holds a value that is not a number"]


def history_header_only(run_dir):
    text = (run_dir / "history.csv").read_text().splitlines()
    (run_dir / "history.csv").write_text(text[0] + "\n")
    return "history.csv", ["no complete row"]


def history_a_folder(run_dir):
    (run_dir / "history.csv").unlink()
    (run_dir / "history.csv").mkdir()
    return "history.csv", ["not a regular file"]


def history_foreign(run_dir):
    for name in ("summary.toml", "deck.resolved.toml"):
        (run_dir / name).unlink()
    (run_dir / "history.csv").write_text("day,sales\n1,20\n2,30\n")
    return "history.csv", ["none of the columns sdec plots"]


def deck_not_toml(run_dir):
    (run_dir / "summary.toml").unlink()
    (run_dir / "deck.resolved.toml").write_bytes(b"\xff\xfe[loading]")
    return "deck.resolved.toml", ["is not text (not UTF-8)"]


# (case, file, what it is made to hold, fragments of the message)
WRITTEN = [
    ("summary_not_toml", "summary.toml", b"[result\npeak = \n", ["is not TOML"]),
    ("summary_result_not_a_table", "summary.toml", b"result = 3\n",
     ["result is not a table", "3"]),
    ("history_binary", "history.csv", bytes(range(256)) * 64, ["is not text (not UTF-8)"]),
    ("history_nul", "history.csv", b"time_s,step\n" + b"\0" * 4096,
     ["holds NUL bytes: binary"]),
    ("history_empty", "history.csv", b"", ["is empty"]),
    ("cracks_garbage", "cracks.csv", b"step,x_m,y_m,z_m,mode\n3,a,b,c,tension\n",
     ["line 2 holds a position that is not a number"]),
    ("cracks_foreign", "cracks.csv", b"what,ever\n1,2\n", ["has no column x_m, y_m, z_m, mode"]),
]


def writer(name, content, frags):
    def breaker(run_dir):
        (run_dir / name).write_bytes(content)
        return name, frags
    return breaker


BROKEN = {case: writer(name, content, frags) for case, name, content, frags in WRITTEN}
BROKEN.update((b.__name__, b) for b in (drop_column, history_garbage, history_header_only,
                                        history_a_folder, history_foreign, deck_not_toml))


def listing(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): (p.stat().st_size if p.is_file() else None)
            for p in sorted(folder.rglob("*"))}


@pytest.mark.parametrize("case", BROKEN)
def test_a_broken_run_folder_is_refused(case, gauge_run, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(gauge_run, run_dir)
    refused(run_dir, *BROKEN[case](run_dir))


def refused(folder: Path, name: str, frags: list[str]) -> None:
    """`sdec plot folder`: exit 2, one line naming the file, nothing written or removed."""
    before = listing(folder)
    r = sdec(["plot", folder])
    assert r.exit_code == 2, r.output
    assert str(folder / name) in r.output
    for frag in frags:
        assert frag in r.output, (frag, r.output)
    assert len(r.output.strip().splitlines()) == 1, r.output
    assert "Traceback" not in r.output
    assert listing(folder) == before  # no figure, nothing removed


def test_an_empty_folder_is_not_a_run(tmp_path):
    r = sdec(["plot", tmp_path])
    assert r.exit_code == 2 and str(tmp_path) in r.output
    assert "not an sdec run, calibration or batch folder" in r.output
    assert list(tmp_path.iterdir()) == []


def test_a_folder_that_is_not_a_run_is_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    (tmp_path / "data.csv").write_text("a,b\n1,2\n")
    r = sdec(["plot", tmp_path])
    assert r.exit_code == 2 and "holds no history.csv" in r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data.csv", "notes.txt"]


def test_a_calibration_folder_that_is_not_one_is_refused(tmp_path):
    (tmp_path / "calibration.toml").write_text('[elastic.before]\nE_over_E_m = "no"\n')
    r = sdec(["plot", tmp_path])
    assert r.exit_code == 2 and str(tmp_path / "calibration.toml") in r.output
    assert "not what sdec calibrate writes" in r.output
    assert [p.name for p in tmp_path.iterdir()] == ["calibration.toml"]


@pytest.mark.slow
def test_the_command_line_never_shows_a_traceback(gauge_run, tmp_path):
    """The real console script (not CliRunner), on a binary history."""
    import os
    import subprocess
    import sys

    run_dir = tmp_path / "run"
    shutil.copytree(gauge_run, run_dir)
    (run_dir / "history.csv").write_bytes(b"\x00\xff\xfe" * 1000)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.run([sys.executable, "-m", "sdec_cli", "plot", str(run_dir)], env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr + p.stdout
    assert str(run_dir / "history.csv") in p.stderr + p.stdout


# --------------------------------------------------------------------------------------------
# batch folders: units and ticks

KEYS = ["material.tensile_strength", "run.seed"]


def make_batch(folder: Path, rows=None, keys=KEYS) -> Path:
    """A batch folder as `sdec batch` leaves it (batch.toml, results.csv), without the runs."""
    import tomli_w

    folder.mkdir()
    (folder / "batch.toml").write_text(tomli_w.dumps({"deck": "decks/tiny.toml", "keys": keys,
                                                      "set": [], "jobs": 4}))
    header = ["job", "folder", "status", *KEYS, "result.peak_stress_Pa",
              "result.young_modulus_Pa", "result.strain_at_peak", "run.steps", "message"]
    rows = rows or [[1, "a", "done", "4e6", "1", 2.1e7, 4.1e10, 0.0011, 300, ""],
                    [2, "b", "done", "4e6", "2", 2.3e7, 4.3e10, 0.0012, 300, ""],
                    [3, "c", "done", "6e6", "1", 3.1e7, 4.2e10, 0.0013, 300, ""],
                    [4, "d", "done", "6e6", "2", 3.3e7, 4.4e10, 0.0014, 300, ""]]
    with open(folder / "results.csv", "w", newline="") as f:
        csv.writer(f).writerows([header, *rows])
    return folder


def test_a_batch_plot_is_in_mpa_against_mpa(tmp_path, axes_drawn):
    out = make_batch(tmp_path / "b")
    r = sdec(["plot", out])
    assert r.exit_code == 0, r.output
    ax = axes_drawn["result.peak_stress_Pa_vs_material.tensile_strength.png"]
    assert ax.get_ylabel() == "result.peak_stress [MPa]"
    assert ax.get_xlabel() == "material.tensile_strength [MPa]"
    lines = ax.get_lines()
    assert [list(ln.get_xdata()) for ln in lines] == [[4.0, 6.0], [4.0, 6.0]]
    assert [list(ln.get_ydata()) for ln in lines] == [[21.0, 31.0], [23.0, 33.0]]
    assert [ln.get_label() for ln in lines] == ["seed = 1", "seed = 2"]


def test_a_batch_plot_against_the_seed_has_integer_ticks(tmp_path, axes_drawn):
    out = make_batch(tmp_path / "b")
    r = sdec(["plot", out, "--x", "run.seed", "--y", "result.young_modulus_Pa"])
    assert r.exit_code == 0, r.output
    ax = axes_drawn["result.young_modulus_Pa_vs_run.seed.png"]
    assert ax.get_ylabel() == "result.young_modulus [GPa]"
    assert ax.get_xlabel() == "run.seed"
    assert [list(ln.get_ydata()) for ln in ax.get_lines()] == [[41.0, 43.0], [42.0, 44.0]]
    assert [ln.get_label() for ln in ax.get_lines()] == ["tensile_strength = 4 MPa",
                                                         "tensile_strength = 6 MPa"]
    ticks = [t for t in ax.get_xticks() if 1 <= t <= 2]
    assert ticks and all(t == int(t) for t in ticks), ax.get_xticks()
    r = sdec(["plot", out, "--x", "run.seed", "--y", "result.strain_at_peak"])
    assert r.exit_code == 0, r.output
    ax = axes_drawn["result.strain_at_peak_vs_run.seed.png"]
    assert ax.get_ylabel() == "result.strain_at_peak [1e-3]"
    assert list(ax.get_lines()[0].get_ydata()) == pytest.approx([1.1, 1.2])


def batch_toml_missing(out):
    (out / "batch.toml").unlink()
    return "", ["no batch.toml", "not an sdec batch folder"]


BROKEN_BATCH = {case: writer(name, content, frags) for case, name, content, frags in [
    ("results_binary", "results.csv", bytes(range(128, 256)) * 8, ["is not text (not UTF-8)"]),
    ("results_no_status", "results.csv", b"job,material.tensile_strength,run.seed\n1,4e6,1\n",
     ["has no column status"]),
    ("results_without_a_key", "results.csv", b"job,status,run.seed\n1,done,1\n",
     ["has no column material.tensile_strength"]),
    ("batch_toml_not_toml", "batch.toml", b"keys = [\n", ["is not TOML"]),
    ("batch_keys_not_a_list", "batch.toml", b"keys = 3.14159\n",
     ["keys is not a list", "3.14"])]}
BROKEN_BATCH["batch_toml_missing"] = batch_toml_missing


@pytest.mark.parametrize("case", BROKEN_BATCH)
def test_a_broken_batch_folder_is_refused(case, tmp_path):
    out = make_batch(tmp_path / "b")
    refused(out, *BROKEN_BATCH[case](out))
