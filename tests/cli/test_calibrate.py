"""`sdec calibrate`: the formulas by hand, the command end to end on the tiny deck through a real
Dask scheduler and two workers, serial == Dask, retry and failure, bad arguments, figures."""

import csv
import math
import os
import socket
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from sdec_cli import calibrate as cal
from sdec_cli.calibrate import samples as cal_samples
from sdec_cli.cli import cli
from sdec_cli.errors import UsageError

ROOT = Path(__file__).resolve().parents[2]
TINY = str(ROOT / "decks" / "tiny.toml")


def run(args):
    return CliRunner().invoke(cli, args)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# --------------------------------------------------------------------------------------------
# the formulas, by hand

def test_energy_factor_by_hand_on_a_made_up_sample():
    # a made-up sample: E_app 48 GPa for a 30 GPa target, nominal section and length
    assert cal.energy_factor(30e9, 48e9) == pytest.approx(0.625)
    assert cal.energy_factor(30e9, 48e9, current=0.8) == pytest.approx(0.5)
    # eq. 21 in full: (E/E_app)(S/S_app)(l_app/l) = (30/48)(2/2.5)(3.3/3)
    assert cal.energy_factor(30e9, 48e9, section=2.0, section_app=2.5, length=3.0,
                             length_app=3.3) == pytest.approx(0.625 * 0.8 * 1.1)
    # eq. 20: a linear sample at strain 3e-4 stores E_app eps^2 V / 2; the continuum ratio
    # is then E / E_app, the same e
    eps, volume = 3e-4, 6.0e-7
    stored = 0.5 * 48e9 * eps ** 2 * volume
    assert stored == pytest.approx(1.296e-3)
    assert cal.energy_ratio(30e9, eps, volume, stored) == pytest.approx(0.625)


def test_dispersion_statistics_by_hand():
    s = cal.set_statistics([1.0, 2.0, 3.0, 4.0])
    assert s["mean"] == 2.5 and s["min"] == 1.0 and s["max"] == 4.0
    assert s["dispersion"] == pytest.approx(3.0 / 2.5)
    # ratios 0.4 0.8 1.2 1.6: deviations -0.6 -0.2 0.2 0.6, population std sqrt(0.2)
    assert s["std_of_ratio_to_mean"] == pytest.approx(math.sqrt(0.2))
    one = cal.set_statistics([7.0])
    assert one["dispersion"] == 0.0 and one["std_of_ratio_to_mean"] == 0.0
    assert math.isnan(cal.set_statistics([1.0, float("nan")])["mean"])


def test_secant_steps_by_hand():
    # y = p^2: from one point with the assumed slope 2 the step is exact; from two points the
    # secant recovers the slope
    p, k = cal.secant_log([(1.0, 1.0)], 4.0, 2.0)
    assert p == pytest.approx(2.0) and k == 2.0
    p, k = cal.secant_log([(1.0, 1.0), (1.5, 2.25)], 9.0, 1.0)
    assert k == pytest.approx(2.0) and p == pytest.approx(3.0)
    p, _ = cal.secant_log([(1.0, 1.0)], 1e6, 1.0)  # clamped to a factor 4
    assert p == pytest.approx(4.0)
    # nu = 0.25 - 0.5 xi: linear secant lands on the target
    p, s = cal.secant_linear([(0.1, 0.2), (0.2, 0.15)], 0.18, -1.0, 1e-4, 10)
    assert s == pytest.approx(-0.5) and p == pytest.approx(0.14)
    # how the affine modulus of eqs. 6-7 moves with xi, at two points by hand:
    # (2.5/0.825)(2/12) and (2.6/1.09)(2.3/12.3)
    assert cal.affine_modulus_shape(0.0) == pytest.approx(2.5 / 0.825 * 2 / 12)
    assert cal.affine_modulus_shape(0.1) == pytest.approx(2.6 / 1.09 * 2.3 / 12.3)


def test_newton_and_broyden_by_hand():
    # J = diag(1, 2, 4): from f = 0 to goal (0.1, 0.2, 0.4) the step is 0.1 everywhere
    jac = np.diag([1.0, 2.0, 4.0])
    assert cal.newton_step(jac, np.zeros(3), np.array([0.1, 0.2, 0.4])) == pytest.approx(
        [0.1, 0.1, 0.1])
    # a step longer than ln 2 in one parameter is shortened, keeping its direction
    dx = cal.newton_step(jac, np.zeros(3), np.array([2.0, 0.0, 0.0]))
    assert dx == pytest.approx([math.log(2.0), 0.0, 0.0])
    # Broyden: the step (0.1, 0, 0) changed f by (0.3, 0.1, 0): the first column becomes
    # (3, 1, 0), the others stay
    new = cal.broyden_update(jac, np.array([0.1, 0.0, 0.0]), np.array([0.3, 0.1, 0.0]))
    assert new == pytest.approx(np.array([[3.0, 0, 0], [1.0, 2, 0], [0, 0, 4]]))
    # an update that makes a parameter lower its own measure is refused
    same = cal.broyden_update(jac, np.array([0.1, 0.0, 0.0]), np.array([-0.1, 0.0, 0.0]))
    assert same is jac


# a smooth synthetic response in place of the tension and compression runs (elastic runs are
# real): sigma_t, sigma_c and the crack energy as powers of T, c and G_l, with cross terms the
# first Jacobian does not know, a curvature, and a scatter from seed to seed

def _synthetic_strengths(monkeypatch, dynamic_above=math.inf):
    """``dynamic_above``: tension samples with a larger G_l drop dynamically (K/U 3 %)."""
    real = cal_samples.run_sample
    calls = {"tension": 0, "compression": 0}

    def fake(resolved, seed):
        ld, m = resolved["loading"], resolved["material"]
        if m["tensile_strength"] >= cal.ELASTIC_STRENGTH:
            return real(resolved, seed)
        calls[ld["programme"]] += 1
        lt, lc, lg = (math.log(m["tensile_strength"] / 7e6), math.log(m["cohesion"] / 20e6),
                      math.log(m["link_fracture_energy"] / 5.0))
        k = 1.0 + 0.02 * (seed - 2)
        sig_t = 5.5e6 * k * math.exp(0.4 * lt + 0.3 * lg + 0.05 * lg * lg)
        sig_c = 45e6 / k * math.exp(0.15 * lt + 0.5 * lc + 0.2 * lg)
        crack = 40.0 * k * math.exp(0.3 * lt + 0.8 * lg - 0.03 * lt * lg)
        tension = ld["programme"] == "tension"
        assert ld["control"] == ("gauge" if tension else "platen")
        dyn = tension and m["link_fracture_energy"] > dynamic_above
        return {"not_followed_reason": "dynamic: K/U 0.03 > 0.01 at 0.40 of the peak" if dyn
                else "", "followed_down_to_over_peak": 0.4 if dyn else 0.04,
                "young_modulus_elastic_Pa": 33e9, "poisson_ratio_elastic": 0.2,
                "work_of_fracture_J_per_m2": 1.2 * crack,
"seed": int(seed), "programme": ld["programme"], "elastic": False,
                "young_modulus_Pa": 30e9, "poisson_ratio": 0.2,
                "peak_stress_Pa": sig_t if tension else sig_c,
                "strain_at_peak": 2e-4, "peak_passed": True,
                "fracture_energy_J_per_m2": 1.4 * crack, "crack_fracture_energy_J_per_m2": crack,
                "peak_strain_over_elastic": 1.9, "followed_to_5_percent": not dyn,
                "no_dynamic_drop": not dyn, "kinetic_after_peak_over_elastic_at_peak": 0.001,
                "post_peak": "softening", "stop_reason": "", "fit_points": 9,
                "final_strain": 1e-3, "final_elastic_J": 1.0, "section_m2": 1.0,
                "volume_m3": 1.0, "energy_factor": m["energy_factor"],
                "interaction_surface_sum_m2": 1.0, "links_per_element": 7.0, "xi": 0.2,
                "voigt_young_modulus_Pa": 30e9, "voigt_poisson_ratio": 0.2, "steps": 1,
                "kernel_ready_s": 0.0, "wall_s": 0.0, "host": "test"}

    monkeypatch.setattr(cal_samples, "run_sample", fake)
    return calls


@pytest.mark.slow
def test_two_first_guesses_end_together(monkeypatch, tmp_path):
    """Uniqueness: T, c and G_l started x0.7 and x1.4 end within 1 % of each other (the
    rounds first on 2 of 3 samples, then on all 3), with the crack energy as the target."""
    calls = _synthetic_strengths(monkeypatch)
    ends = []
    for f in (0.7, 1.4):
        out = tmp_path / f"x{f}"
        cal.calibrate_job(TINY, samples=3, workers=1, outdir=str(out), quiet=True, overrides=[
            "material.softening_law=fracture_energy", f"material.tensile_strength={7e6 * f}",
            f"material.cohesion={20e6 * f}", f"material.link_fracture_energy={5.0 * f}"])
        rec = tomllib.loads((out / "calibration.toml").read_text())
        res = rec["results"]
        for name in ("tensile_strength_Pa", "compressive_strength_Pa",
                     "crack_fracture_energy_J_per_m2"):
            assert res[name]["reached"], (f, name, res[name])
        assert "fracture_energy_J_per_m2" not in res  # the crack's, not the total
        assert res["crack_fracture_energy_J_per_m2"]["tolerance"] == 0.30
        # the peak strain is checked (1.9 > 1.3: not reached), never identified
        assert not res["peak_strain_over_elastic"]["reached"]
        assert rec["calibration"]["status"].startswith("identified targets reached")
        c = rec["calibrated"]
        assert "link_fracture_energy" in c["identified"]
        assert c["first_guess"]["tensile_strength_Pa"] == pytest.approx(7e6 * f)
        deck = tomllib.loads((out / "calibrated.toml").read_text())
        assert deck["material"]["link_fracture_energy"] == c["link_fracture_energy_J_per_m2"]
        ends.append(np.array([c["tensile_strength_Pa"], c["cohesion_Pa"],
                              c["link_fracture_energy_J_per_m2"]]))
        # few rounds: at most 8 on the subset (4 runs each) and 2 on all (2 new runs each)
        assert rec["calibration"]["runs"] <= 6 + 8 * 4 + 2 * 2 + 2 * 6
    assert np.max(np.abs(ends[0] / ends[1] - 1.0)) < 0.01, ends
    assert calls["tension"] == calls["compression"]  # the same rounds identify all three


def test_rejection_names_every_sample_not_followed():
    tens = {"samples": [
        {"seed": 1, "followed_to_5_percent": True},
        {"seed": 2, "followed_to_5_percent": False,
         "not_followed_reason": "dynamic: K/U 0.03 > 0.01 at 0.40 of the peak"},
        {"seed": 3, "followed_to_5_percent": False, "followed_down_to_over_peak": 0.31}]}
    assert cal.procedure.rejection(tens) == (
        "seed 2: dynamic: K/U 0.03 > 0.01 at 0.40 of the peak; "
        "seed 3: followed only to 0.31 of the peak")
    assert cal.procedure.rejection({"samples": tens["samples"][:1]}) == ""


@pytest.mark.slow
def test_a_dynamic_candidate_is_rejected(monkeypatch, tmp_path):
    """The crack energy reaches its target only with G_l above 6 J/m2 (x1.66 of the first
    guess), where every tension sample drops dynamically: the calibration ends on a candidate
    whose samples were followed, misses the energy target (exit 3) and says why in
    calibration.toml and samples.csv."""
    _synthetic_strengths(monkeypatch, dynamic_above=6.0)
    out = tmp_path / "dyn"
    with pytest.raises(cal.job.TargetsMissed) as missed:
        cal.calibrate_job(TINY, samples=3, workers=1, outdir=str(out), quiet=True,
                          missed_is_error=True, overrides=[
                              "material.softening_law=fracture_energy",
                              "material.tensile_strength=7e6", "material.cohesion=20e6",
                              "material.link_fracture_energy=5.0"])
    assert missed.value.exit_code == 3
    rec = tomllib.loads((out / "calibration.toml").read_text())
    assert rec["calibrated"]["link_fracture_energy_J_per_m2"] <= 6.0
    energy = rec["results"]["crack_fracture_energy_J_per_m2"]
    assert not energy["reached"] and energy["rejected"] == ""
    assert energy["samples_followed_to_5_percent"] == energy["samples"] == 3
    rejected = [r for r in rec["iterations"] if r["kind"] == "tension"
                and r["link_fracture_energy_J_per_m2"] > 6.0]
    assert rejected  # candidates above 6 J/m2 were run, and none was kept
    log = (out / "calibration.log").read_text()
    assert "candidate rejected: seed 1: dynamic: K/U 0.03" in log
    rows = _rows(out / "samples.csv")
    assert all(r["tension_followed_to_5_percent"] == "True" for r in rows)
    assert rows[0]["tension_young_modulus_elastic_Pa"] == repr(33e9)


@pytest.mark.slow
def test_the_work_of_fracture_as_the_energy_target(monkeypatch, tmp_path):
    """targets fracture_energy_measure = work_of_fracture_J_per_m2 (the synthetic work of
    fracture is 1.2 x the crack energy): identified within its 20 % and reported so."""
    _synthetic_strengths(monkeypatch)
    out = tmp_path / "wof"
    cal.calibrate_job(TINY, samples=3, workers=1, outdir=str(out), quiet=True,
                      targets={"fracture_energy_measure": "work_of_fracture_J_per_m2"},
                      overrides=["material.softening_law=fracture_energy",
                                 "material.tensile_strength=7e6", "material.cohesion=20e6",
                                 "material.link_fracture_energy=5.0"])
    rec = tomllib.loads((out / "calibration.toml").read_text())
    wof = rec["results"]["work_of_fracture_J_per_m2"]
    assert wof["reached"] and wof["tolerance"] == 0.20
    assert "crack_fracture_energy_J_per_m2" not in rec["results"]
    assert rec["targets"]["work_of_fracture_J_per_m2"] == 60.0


def test_an_unknown_energy_measure_is_refused(tmp_path):
    with pytest.raises(UsageError, match="fracture_energy_measure must be one of"):
        cal.calibrate_job(TINY, samples=3, workers=1, outdir=str(tmp_path / "x"), quiet=True,
                          targets={"fracture_energy_measure": "sigma_w_area_J_per_m2"})
    assert not (tmp_path / "x").exists()


# --------------------------------------------------------------------------------------------
# a real Dask cluster: `dask scheduler` and two `dask worker` processes on 127.0.0.1

@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    pytest.importorskip("distributed")
    dask_exe = Path(sys.executable).with_name("dask")
    if not dask_exe.exists():
        pytest.skip("the dask command is not installed next to python")
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in
                                                         [os.environ.get("PYTHONPATH")] if p]))
    logdir = tmp_path_factory.mktemp("dask")
    procs = []

    def start(name, args):
        out = open(logdir / f"{name}.log", "w")
        procs.append((subprocess.Popen([str(dask_exe), *args], env=env, stdout=out,
                                       stderr=subprocess.STDOUT), out))

    try:
        start("scheduler", ["scheduler", "--host", "127.0.0.1", "--port", str(port),
                            "--no-dashboard"])
        for k in range(2):
            start(f"worker{k}", ["worker", addr, "--nthreads", "1", "--nworkers", "1",
                                 "--host", "127.0.0.1", "--no-dashboard", "--name",
                                 f"sdec-test-{k}"])
        from distributed import Client

        deadline = time.monotonic() + 60
        while True:
            try:
                with Client(addr, timeout=5) as client:
                    client.wait_for_workers(2, timeout=max(1, deadline - time.monotonic()))
                break
            except (OSError, TimeoutError):
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        yield addr
    finally:
        try:  # a clean stop: the scheduler closes itself and its workers
            from distributed import Client

            with Client(addr, timeout=5) as client:
                client.shutdown()
        except Exception:  # noqa: BLE001 - then by signal below
            pass
        for p, out in reversed(procs):  # workers first, then the scheduler
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.terminate()
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            out.close()


@pytest.fixture(scope="module")
def serial_elastic(tmp_path_factory):
    out = tmp_path_factory.mktemp("cal") / "serial"
    cal.calibrate_job(TINY, samples=2, workers=1, outdir=str(out), quiet=True,
                      elastic_only=True)
    return out


@pytest.mark.slow
def test_command_end_to_end_through_a_scheduler(scheduler, tmp_path):
    out = tmp_path / "cal"
    r = run(["calibrate", TINY, "--samples", "2", "--scheduler", scheduler, "-o", str(out),
             "--quiet"])
    # the tiny deck's tension (the paper's law) drops dynamically, K/U above 1 % after the peak,
    # at every candidate: each is rejected, and the calibration ends with exit 3 saying why
    assert r.exit_code == 3, r.output
    assert "every candidate run was rejected" in r.output and "dynamic: K/U" in r.output
    assert "Traceback" not in r.output
    assert "status:" in r.output and "before" in r.output and "after" in r.output
    for name in ("calibration.toml", "samples.csv", "calibrated.toml", "calibration.log"):
        assert (out / name).is_file(), name
    rec = tomllib.loads((out / "calibration.toml").read_text())
    assert rec["calibration"]["seeds"] == [1, 2]
    assert "Dask scheduler" in rec["calibration"]["executor"]
    el = rec["elastic"]
    for tag in ("before", "after", "calibrated"):
        for key in ("mean", "dispersion", "std_of_ratio_to_mean"):
            assert math.isfinite(el[tag]["young_modulus"][key])
            assert math.isfinite(el[tag]["poisson"][key])
    # the energy criterion: e per seed from eq. 21, close to eq. 20, E of every sample ~ E
    ef = rec["energy_factor"]
    for b, e, E in zip(el["before"]["young_modulus_Pa"], ef["after_eq21"],
                       el["after"]["young_modulus_Pa"]):
        assert e == pytest.approx(30e9 / b)
        assert E == pytest.approx(30e9, rel=0.01)
    assert max(abs(d) for d in ef["eq20_over_eq21_minus_1"]) < 0.02
    assert el["after"]["young_modulus"]["dispersion"] < el["before"]["young_modulus"][
        "dispersion"]
    # what is reported as reached is what the numbers say, never more
    res = rec["results"]
    for name, v in res.items():
        if isinstance(v, dict) and v.get("bound"):  # the peak strain: an upper bound
            assert v["reached"] == (v["value"] <= v["target"]) and not v["identified"]
        elif isinstance(v, dict):
            assert v["reached"] == (abs(v["value"] / v["target"] - 1) <= v["tolerance"]
                                    and v.get("post_peak_ok", True))
    assert res["young_modulus_Pa"]["reached"] and res["poisson_ratio"]["reached"]
    assert res["all_reached"] == all(v["reached"] for v in res.values() if isinstance(v, dict))
    assert (rec["calibration"]["status"] == "all targets reached") == res["all_reached"]
    assert {"tension", "compression"} <= set(rec["strength"])
    # the paper's law: the total G_f is the energy target, beta identified, no "raise beta"
    assert "fracture_energy_J_per_m2" in res and "crack_fracture_energy_J_per_m2" not in res
    assert "softening_factor" in rec["calibrated"]["identified"]
    # the strength dispersions beside the paper's
    d = rec["strength"]["dispersions"]
    assert d["paper_tension_std_over_mean"] == 0.083 and d["paper_compression_dispersion"] == 0.19
    sig_t = np.array(rec["strength"]["tension"]["tensile_strength_Pa"])
    assert d["tension_std_over_mean"] == pytest.approx(np.std(sig_t) / sig_t.mean())
    # calibrated.toml: the deck's seed and its energy factor; runs as it is and as tension and
    # Hopkinson tests
    deck = tomllib.loads((out / "calibrated.toml").read_text())
    assert deck["run"]["seed"] == 1
    assert deck["material"]["energy_factor"] == rec["energy_factor"]["calibrated"][0]
    assert deck["material"]["stiffness_ratio"] == rec["calibrated"]["stiffness_ratio"]
    assert deck["material"]["cohesion"] == rec["calibrated"]["cohesion_Pa"]
    assert "damping" not in deck["loading"]  # the programme's default, so hopkinson gets 0
    for programme in ("compression", "tension", "hopkinson"):
        args = ["run", str(out / "calibrated.toml"), "-o", str(tmp_path / programme), "-q",
                "--set", f"loading.programme={programme}"]
        if programme == "compression":
            args = args[:-2]
        r = run(args)
        assert r.exit_code == 0, (programme, r.output)
        summary = tomllib.loads((tmp_path / programme / "summary.toml").read_text())
        assert summary["result"]["programme"] == programme
    # the figures (paper Figs. 5-7 and the strengths), through `sdec plot`
    pytest.importorskip("matplotlib")
    r = run(["plot", str(out)])
    assert r.exit_code == 0, r.output
    for name in ("calibration_E.png", "calibration_nu.png", "calibration_E_vs_surface.png",
                 "calibration_strength.png"):
        assert (out / name).stat().st_size > 1000, name


@pytest.mark.slow
def test_serial_and_dask_give_identical_results(scheduler, serial_elastic, tmp_path):
    out = tmp_path / "dask"
    cal.calibrate_job(TINY, samples=2, scheduler=scheduler, outdir=str(out), quiet=True,
                      elastic_only=True)
    assert (out / "samples.csv").read_bytes() == (serial_elastic / "samples.csv").read_bytes()
    a = tomllib.loads((out / "calibration.toml").read_text())
    b = tomllib.loads((serial_elastic / "calibration.toml").read_text())
    for key in ("elastic", "energy_factor", "calibrated", "results", "affine_estimate"):
        assert a[key] == b[key], key
    assert (out / "calibrated.toml").read_text() == (serial_elastic / "calibrated.toml").read_text()


# --------------------------------------------------------------------------------------------
# failures: retried once, never dropped; twice stops with exit 1 naming the seed

# the executors call the sample function by its name in sdec_cli.calibrate.samples: the
# replacement goes there

def _fail_once(monkeypatch, seed):
    real = cal_samples.run_sample
    calls = {"n": 0}

    def flaky(resolved, s):
        if s == seed and calls["n"] == 0:
            calls["n"] += 1
            raise RuntimeError("worker lost (test)")
        return real(resolved, s)

    monkeypatch.setattr(cal_samples, "run_sample", flaky)
    return calls


def test_a_failed_sample_is_retried_once_serial(monkeypatch, serial_elastic, tmp_path, capsys):
    calls = _fail_once(monkeypatch, 2)
    out = tmp_path / "retry"
    cal.calibrate_job(TINY, samples=2, workers=1, outdir=str(out), elastic_only=True)
    assert calls["n"] == 1
    log = (out / "calibration.log").read_text()
    assert "seed 2 failed (RuntimeError: worker lost (test)); retrying once" in log
    assert (out / "samples.csv").read_bytes() == (serial_elastic / "samples.csv").read_bytes()


@pytest.mark.slow
@pytest.mark.dask
def test_a_failed_sample_is_retried_once_dask(monkeypatch, serial_elastic, tmp_path):
    distributed = pytest.importorskip("distributed")
    calls = _fail_once(monkeypatch, 1)
    # workers in threads of this process see the replaced function
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  protocol="tcp", host="127.0.0.1",
                                  dashboard_address=":0") as lc:
        out = tmp_path / "retry"
        cal.calibrate_job(TINY, samples=2, scheduler=lc.scheduler_address, outdir=str(out),
                          quiet=True, elastic_only=True)
    assert calls["n"] == 1
    assert "retrying once" in (out / "calibration.log").read_text()
    assert (out / "samples.csv").read_bytes() == (serial_elastic / "samples.csv").read_bytes()


def test_a_sample_failing_twice_stops_with_exit_1(monkeypatch, tmp_path):
    real = cal_samples.run_sample

    def broken(resolved, s):
        if s == 2:
            raise RuntimeError("segfault (test)")
        return real(resolved, s)

    monkeypatch.setattr(cal_samples, "run_sample", broken)
    out = tmp_path / "broken"
    r = run(["calibrate", TINY, "--samples", "2", "--workers", "1", "-o", str(out), "-q"])
    assert r.exit_code == 1
    assert "seed 2 failed twice" in r.output and "segfault (test)" in r.output
    assert "Traceback" not in r.output
    rec = tomllib.loads((out / "calibration.toml").read_text())
    assert rec["calibration"]["status"] == "stopped"
    assert "seed 2" in rec["calibration"]["note"]
    assert not (out / "calibrated.toml").exists()


# --------------------------------------------------------------------------------------------
# bad arguments: clear message, exit 2, nothing written

@pytest.mark.slow
def test_unreachable_scheduler_is_a_clear_error(tmp_path):
    dask = pytest.importorskip("dask")
    pytest.importorskip("distributed")
    out = tmp_path / "never"
    with dask.config.set({"distributed.comm.timeouts.connect": "2s"}):
        r = run(["calibrate", TINY, "--samples", "2", "--scheduler",
                 f"tcp://127.0.0.1:{_free_port()}", "-o", str(out)])
    assert r.exit_code == 2, r.output
    assert "cannot connect to a Dask scheduler" in r.output and "Traceback" not in r.output
    assert not out.exists()
    r = run(["calibrate", TINY, "--scheduler", "not an address", "-o", str(out)])
    assert r.exit_code == 2 and "not a scheduler address" in r.output
    assert not out.exists()


def test_bad_deck_and_existing_folder(tmp_path):
    out = tmp_path / "never"
    r = run(["calibrate", TINY, "--set", "material.poisson_ratio=0.7", "-o", str(out)])
    assert r.exit_code == 2 and "material.poisson_ratio" in r.output
    r = run(["calibrate", str(ROOT / "tests" / "bad_inputs" / "unknown_key_typo.toml"), "-o",
             str(out)])
    assert r.exit_code == 2 and "Traceback" not in r.output
    r = run(["calibrate", TINY, "--set", "material.stiffness_law=affine", "-o", str(out)])
    assert r.exit_code == 2 and "stiffness_law" in r.output
    assert not out.exists()
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    r = run(["calibrate", TINY, "-o", str(out)])
    assert r.exit_code == 2 and "--force" in r.output
    assert (out / "keep.txt").read_text() == "mine"
    with pytest.raises(UsageError, match="positive"):
        cal.calibrate_job(TINY, samples=1, workers=1, outdir=str(tmp_path / "t"),
                          targets={"tensile_strength": -1.0})
    with pytest.raises(UsageError, match="calibration targets"):
        cal.calibrate_job(TINY, samples=1, workers=1, outdir=str(tmp_path / "t"),
                          targets={"no_such_target": 1.0})
    assert not (tmp_path / "t").exists()


def test_without_dask_the_samples_run_serially(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    out = tmp_path / "nodask"
    cal.calibrate_job(TINY, samples=1, workers=2, outdir=str(out), elastic_only=True)
    err = capsys.readouterr().err
    assert "Dask is not installed" in err and "sdec[cluster]" in err
    rec = tomllib.loads((out / "calibration.toml").read_text())
    assert rec["calibration"]["executor"].startswith("serial")
    with pytest.raises(UsageError, match="sdec\\[cluster\\]"):
        cal.calibrate_job(TINY, samples=1, scheduler="tcp://127.0.0.1:1",
                          outdir=str(tmp_path / "x"))


def test_plot_without_matplotlib_names_the_extra(monkeypatch, serial_elastic):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    with pytest.raises(UsageError, match="sdec\\[plot\\]"):
        cal.plot_calibration(serial_elastic)


@pytest.mark.slow
def test_elastic_only_tables(serial_elastic):
    rows = _rows(serial_elastic / "samples.csv")
    assert [r["seed"] for r in rows] == ["1", "2"]
    rec = tomllib.loads((serial_elastic / "calibration.toml").read_text())
    for r, e in zip(rows, rec["energy_factor"]["after_eq21"]):
        assert float(r["energy_factor_after"]) == e
        assert float(r["energy_factor_after"]) == pytest.approx(
            30e9 / float(r["young_modulus_before_Pa"]))
    assert rec["calibration"]["status"].endswith("(elastic phase only)")
    assert "strength" not in rec
    s = rec["elastic"]["before"]["young_modulus"]
    values = np.array(rec["elastic"]["before"]["young_modulus_Pa"])
    assert s["dispersion"] == pytest.approx((values.max() - values.min()) / values.mean())
