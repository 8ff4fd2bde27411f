"""sdec's whole step against LAMMPS `bond_style bpm/spring` on the same link set, one core each.

    pip install lammps[mpi]            # or: pip install sdec[lammps]; never needed by the tests
    python benchmarks/bench_lammps.py [--specimens 2000,6200] [--steps 1000] [--rounds 3]
                                      [--pair zero|granular] [--break yes|no]
                                      [--bond spring|rotational]

For each benchmark specimen (`_common.SPECIMENS`, as `bench_step.py` builds them: compression at
1/s after 200 steps), the elements and links are written as a LAMMPS data file: the same
positions (the reference ones, so that LAMMPS' bond length at rest is sdec's D_eq), radii and
masses (atom_style bpm/sphere, density = mass / volume), one bond per sdec link with its own
bond type whose stiffness is sdec's K_n = kappa A / D_eq, and sdec's velocities of that moment.
LAMMPS then runs `fix nve` (translations only, as sdec) on 1 MPI rank and 1 OpenMP thread at
sdec's time step, with `pair_style zero` (no contact force: the most favourable to LAMMPS; sdec
has about one contact listed at this stage) or `granular` (a Hookean contact where unbonded
spheres overlap; bonded pairs are excluded by `special_bonds lj 0 1 1`); the neighbour list is
rebuilt only when an element has moved half of sdec's skin (the count is printed).  LAMMPS runs
in its own process (its OpenMP runtime is not numba's), alternating with sdec's whole step
(`bench_step.py`'s measurement: best of 5 repeats of the same steps from the same state, 1
thread) for ``--rounds`` rounds; each prints bond-updates/s (links x steps / loop time) and the
ratio sdec / LAMMPS, by wall time and by CPU time (LAMMPS' "% CPU use" of the loop; on a shared
machine the CPU time is the steadier of the two).  Beside, in the same run: where sdec's step goes (`bench_kernels.py`'s
passes: link law alone, link law + scatter onto the elements, integration alone), a ladder of
link passes (a bare central spring, the same plus sdec's shear trial of eq. 5, sdec's whole
link law: CPU ns per link) and the bare-spring yardstick of `bench_step.py`.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))

import numpy as np  # noqa: E402

from _common import build_loading, load_average, record, timed  # noqa: E402


# ---- the LAMMPS side (run in a child process) ------------------------------------------------
def load_lammps():
    """The lammps module; the wheel links libmpi.so.12 from the mpich wheel, which pip puts in
    <prefix>/lib, outside the loader's path: loaded by hand first when it is there."""
    lib = Path(sys.prefix) / "lib" / "libmpi.so.12"
    if lib.is_file():
        ctypes.CDLL(str(lib), ctypes.RTLD_GLOBAL)
    import lammps

    return lammps


def write_data(path: Path, pos, radius, mass, vel, li, lj) -> None:
    """A LAMMPS data file (atom_style bpm/sphere): atoms, velocities, one bond type per bond."""
    lo = pos.min(axis=0) - 2 * radius.max()
    hi = pos.max(axis=0) + 2 * radius.max()
    density = mass / (4.0 / 3.0 * np.pi * radius ** 3)
    n, m = len(pos), len(li)
    with open(path, "w") as f:
        f.write(f"sdec link set\n\n{n} atoms\n1 atom types\n{m} bonds\n{m} bond types\n\n")
        for k, ax in enumerate("xyz"):
            f.write(f"{lo[k]:.17g} {hi[k]:.17g} {ax}lo {ax}hi\n")
        f.write("\nAtoms # bpm/sphere\n\n")  # id molecule type diameter density x y z
        for a in range(n):
            f.write(f"{a + 1} 1 1 {2 * radius[a]:.17g} {density[a]:.17g} {pos[a, 0]:.17g} "
                    f"{pos[a, 1]:.17g} {pos[a, 2]:.17g}\n")
        f.write("\nVelocities\n\n")  # id vx vy vz wx wy wz
        for a in range(n):
            f.write(f"{a + 1} {vel[a, 0]:.17g} {vel[a, 1]:.17g} {vel[a, 2]:.17g} 0 0 0\n")
        f.write("\nBonds\n\n")
        for q in range(m):
            f.write(f"{q + 1} {q + 1} {li[q] + 1} {lj[q] + 1}\n")


def lammps_child(spec: dict) -> dict:
    """Run LAMMPS as told by ``spec``; returns loop times, neighbour builds and the breakdown."""
    lammps = load_lammps()
    log = Path(spec["dir"]) / "log.lammps"
    lmp = lammps.lammps(cmdargs=["-log", str(log), "-screen", "none", "-nocite"])
    brk = spec["break"]
    # bond breaking needs newton off for bonds unless the pair style is overlaid (LAMMPS' rule)
    newton = "on off" if brk == "yes" else "on"
    lmp.commands_string(f"""
units si
atom_style bpm/sphere
boundary s s s
newton {newton}
atom_modify map array
comm_modify vel yes
read_data {spec['data']}
bond_style bpm/{spec['bond']} break {brk}{' smooth no' if brk == 'no' else ''}
""")
    kn = np.load(spec["kn"])
    # the bond's critical strain far out of reach: no bond breaks in the benchmark
    if spec["bond"] == "spring":  # k, critical strain, damping
        coeffs = [f"bond_coeff {q + 1} {kn[q]:.17g} 1e9 0.0" for q in range(len(kn))]
    else:  # rotational: Kr Ks Kt Kb, critical forces and torques, four dampings
        xi = spec["xi"]
        coeffs = [f"bond_coeff {q + 1} {kn[q]:.17g} {xi * kn[q]:.17g} 0.0 0.0 1e9 1e9 1e9 1e9 "
                  "0.0 0.0 0.0 0.0" for q in range(len(kn))]
    lmp.commands_list(coeffs)
    cut = spec["cutoff"]
    # granular: a Hookean contact where two unbonded spheres overlap (sdec's contacts, without
    # friction history); zero: no contact force, only the neighbour list at rebuilds
    pair = (f"pair_style granular\npair_coeff * * hooke {spec['contact_k']:.17g} 0.0 "
            "tangential linear_nohistory 0.0 0.0"
            if spec["pair"] == "granular" else f"pair_style zero {cut:.17g}\npair_coeff * *")
    lmp.commands_string(f"""
special_bonds lj 0 1 1 coul 1 1 1
{pair}
neighbor {spec['skin']:.17g} bin
neigh_modify every 1 delay 0 check yes
fix 1 all {'nve' if spec['bond'] == 'spring' else 'nve/bpm/sphere'}
timestep {spec['dt']:.17g}
thermo 0
run 100
""")
    loops, cpus, builds = [], [], []
    for _ in range(spec["repeat"]):
        lmp.command(f"run {spec['steps']}")
        text = log.read_text()
        last = text[text.rindex("Loop time of"):]
        loops.append(float(re.search(r"Loop time of (\S+)", last).group(1)))
        cpus.append(loops[-1] * float(re.search(r"(\S+)% CPU use", last).group(1)) / 100)
        builds.append(int(re.search(r"Neighbor list builds = (\d+)", last).group(1)))
    shares = {k: float(v) for k, v in re.findall(
        r"^(Pair|Bond|Neigh|Comm|Output|Modify|Other)\s*\|.*\|\s*(\S+)\s*$", last, re.M)}
    version = lmp.version()
    lmp.close()
    return {"loops": loops, "cpus": cpus, "builds": builds, "shares": shares,
            "version": version}


def run_lammps(spec: dict) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    out = subprocess.run([sys.executable, __file__, "--child", json.dumps(spec)], env=env,
                         capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"LAMMPS failed:\n{out.stdout[-2000:]}\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


# ---- the sdec side ---------------------------------------------------------------------------
def ladder_kernels():
    """Link passes from a bare central spring up to sdec's law (serial, into the pair's force
    vector, no scatter): what each part of the law costs per link."""
    import math

    import numba

    from sdec_cli.kernels.laws import shear_trial

    @numba.njit(error_model="numpy")
    def central(pos, li, lj, d_eq, kn, fvec):
        for q in range(li.shape[0]):
            a = li[q]
            b = lj[q]
            dx = pos[b, 0] - pos[a, 0]
            dy = pos[b, 1] - pos[a, 1]
            dz = pos[b, 2] - pos[a, 2]
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            f = kn[q] * (d_eq[q] - d) / d
            fvec[q, 0] = f * dx
            fvec[q, 1] = f * dy
            fvec[q, 2] = f * dz

    @numba.njit(error_model="numpy")
    def central_shear(pos, vel, li, lj, d_eq, kn, xi, dt, fs, fn, fvec):
        # + eq. 5: the stored shear force carried by the rotation of the branch vector, the
        # tangential increment, the projection (sdec's own shear_trial); no limits, no history
        for q in range(li.shape[0]):
            a = li[q]
            b = lj[q]
            d, nx, ny, nz, _, f0, f1, f2 = shear_trial(
                pos[a, 0], pos[a, 1], pos[a, 2], pos[b, 0], pos[b, 1], pos[b, 2], vel[a, 0],
                vel[a, 1], vel[a, 2], vel[b, 0], vel[b, 1], vel[b, 2], dt, xi * kn[q], fs[q, 0],
                fs[q, 1], fs[q, 2])
            f = kn[q] * (d_eq[q] - d)
            fs[q, 0] = f0
            fs[q, 1] = f1
            fs[q, 2] = f2
            fn[q] = f
            fvec[q, 0] = f * nx + f0
            fvec[q, 1] = f * ny + f1
            fvec[q, 2] = f * nz + f2

    return central, central_shear


def sdec_ladder(sim) -> dict:
    """CPU ns per link of: a central spring, + sdec's shear trial, sdec's whole link law one
    link after the other (forces.link_forces, no scatter), and the step's link pass
    (forces.link_leaves: blocks of links, vectorised, with the scatter)."""
    from sdec_cli.kernels import forces, partition

    central, central_shear = ladder_kernels()
    e, lk = sim.state.elements, sim.state.links
    kn = sim.law.kappa * lk.area / lk.d_eq
    fvec, fs, fn = np.zeros((lk.m, 3)), lk.fs.copy(), lk.fn.copy()
    kb, kl, _, kg = sim.kernel_args()
    kf = kb._replace(leaf_force=kb.leaf_force.copy())
    runs = {"central spring": lambda: central(e.pos, lk.i, lk.j, lk.d_eq, kn, fvec),
            "+ shear (eq. 5)": lambda: central_shear(e.pos, e.vel, lk.i, lk.j, lk.d_eq, kn,
                                                     sim.law.xi, sim.dt, fs, fn, fvec),
            "sdec link law": lambda: forces.link_forces(kb, kl, sim.dt, sim.law, 0),
            "sdec link pass": lambda: forces.link_leaves(0, partition.LEAVES, kg.links, kf, kl,
                                                         sim.dt, sim.law, 0)}
    out = {}
    for name, fn_ in runs.items():
        fn_()
        _, cpu = timed(fn_, repeat=50, best=True)
        out[name] = cpu / lk.m * 1e9
    return out


def sdec_breakdown(sim, steps: int) -> dict:
    """CPU seconds per step of bench_kernels.py's passes on this simulation (1 thread; CPU
    time, since on a shared machine a long measurement is preempted more than a short one)."""
    from sdec_cli.kernels import forces, partition
    from sdec_cli import kernel_shares

    kb, kl, _, kg = sim.kernel_args()
    kf = kb._replace(leaf_force=kb.leaf_force.copy())
    # the step's link pass: the law and the scatter in one (blocks of links)
    _, links = timed(lambda: forces.link_leaves(0, partition.LEAVES, kg.links, kf, kl, sim.dt,
                                                sim.law, 0), repeat=50, best=True)
    _, integ = timed(lambda: kernel_shares.seconds_alone(sim, steps, False, False), repeat=5,
                     best=True)
    return {"links": links, "integration": integ / steps}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--specimens", default="2000,6200")
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--rounds", type=int, default=3, help="alternations sdec / LAMMPS")
    ap.add_argument("--pair", default="zero", choices=["zero", "granular"],
                    help="contacts of unbonded elements in LAMMPS: none (zero) or Hookean")
    ap.add_argument("--bond", default="spring", choices=["spring", "rotational"],
                    help="bpm/spring (central, the simplest peer) or bpm/rotational (normal, "
                         "shear, twist and bending, with fix nve/bpm/sphere)")
    ap.add_argument("--break", dest="brk", default="yes", choices=["yes", "no"],
                    help="bpm/spring checks each bond for rupture (yes: as sdec does)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(lammps_child(json.loads(args.child))))
        return
    try:
        load_lammps()
    except (ImportError, OSError) as exc:
        sys.exit(f"bench_lammps: LAMMPS is not importable ({exc}); pip install 'lammps[mpi]'")

    import numba

    from bench_step import bare_spring_rate

    rows, parts, version = [], [], "?"
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.specimens.split(","):
            deck, sim = build_loading(name, 200)
            numba.set_num_threads(1)  # the build set run.threads = 0: every core
            e, lk = sim.state.elements, sim.state.links
            start = {k: v.copy() for k, v in sim.state_arrays().items()}, sim.state_attrs()

            def sdec_steps():
                sim.restore({k: v.copy() for k, v in start[0].items()}, start[1])
                t0, c0 = time.perf_counter(), time.process_time()
                sim.advance(args.steps)
                return time.perf_counter() - t0, time.process_time() - c0

            kn = sim.law.kappa * lk.area / lk.d_eq
            d = Path(tmp) / name
            d.mkdir()
            write_data(d / "specimen.data", e.pos0, e.radius, e.mass, e.vel, lk.i, lk.j)
            np.save(d / "kn.npy", kn)
            spec = {"dir": str(d), "data": str(d / "specimen.data"), "kn": str(d / "kn.npy"),
                    "dt": sim.dt, "steps": args.steps, "repeat": 5, "pair": args.pair,
                    "break": args.brk, "bond": args.bond, "xi": float(sim.law.xi),
                    "cutoff": 2.0 * float(e.radius.max()),
                    "skin": float(sim.skin), "contact_k": float(np.median(kn))}
            for r in range(args.rounds):
                load = load_average()
                sdec = [sdec_steps() for _ in range(5)]
                lmp = run_lammps(spec)
                version = lmp["version"]
                upd = lk.m * args.steps / 1e6
                s_rate, l_rate = upd / min(w for w, _ in sdec), upd / min(lmp["loops"])
                s_cpu, l_cpu = upd / min(c for _, c in sdec), upd / min(lmp["cpus"])
                rows.append([name, r + 1, e.n, lk.m, load, s_rate, l_rate, s_rate / l_rate,
                             s_cpu, l_cpu, s_cpu / l_cpu, max(lmp["builds"]), lmp["shares"].get("Bond", float("nan")),
                             lmp["shares"].get("Pair", float("nan")),
                             lmp["shares"].get("Modify", float("nan"))])
                print(rows[-1], flush=True)
            # where sdec's step goes, and the yardstick, in the same run
            step = min(c for _, c in (sdec_steps() for _ in range(5))) / args.steps
            b = sdec_breakdown(sim, 100)
            yard = bare_spring_rate(sim, args.steps)
            links, integ = b["links"], b["integration"]
            lad = sdec_ladder(sim)
            lmp_ns = min(1e3 / r[9] for r in rows if r[0] == name)  # LAMMPS CPU ns per bond
            parts.append([name, lk.m, step * 1e6, 100 * links / step, 100 * integ / step,
                          100 * (step - links - integ) / step, step / lk.m * 1e9, lmp_ns,
                          lad["central spring"], lad["+ shear (eq. 5)"], lad["sdec link law"],
                          lad["sdec link pass"], yard])
    fix = "nve" if args.bond == "spring" else "nve/bpm/sphere"
    note = (f"LAMMPS {version} bpm/{args.bond} (break {args.brk}), pair_style {args.pair}, "
            f"fix {fix}, "
            f"1 rank x 1 OpenMP thread; sdec 1 thread; {args.steps} steps, best of 5 each")
    record(f"sdec against LAMMPS bpm/{args.bond} (bench_lammps.py)",
           ["specimen", "round", "elements", "links", "load average", "sdec M bond-upd/s",
            "LAMMPS M bond-upd/s", "sdec / LAMMPS", "sdec per CPU s", "LAMMPS per CPU s",
            "sdec / LAMMPS (CPU)", "LAMMPS neighbour builds",
            "LAMMPS Bond %", "LAMMPS Pair %", "LAMMPS Modify %"], rows, note=note)
    record("Where sdec's step goes (bench_lammps.py)",
           ["specimen", "links", "step us", "link pass (law + scatter) %", "integration %",
            "rest % (contacts, calls)", "sdec step ns/link", "LAMMPS step ns/bond",
            "pass: central spring ns/link", "pass: + shear (eq. 5) ns/link",
            "pass: sdec link law, scalar ns/link", "the step's link pass ns/link",
            "bare spring step M/s (wall)"], parts,
           note="1 thread, CPU time; the passes of bench_kernels.py and a ladder of link passes "
                "(no scatter but the last) timed on the same state")


if __name__ == "__main__":
    main()
