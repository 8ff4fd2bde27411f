"""Quasistatic programmes end to end: wall time of `sdec run` and rate sensitivity.

    python benchmarks/bench_quasistatic.py [--rates 1,0.5] [--programme compression]
                                           [--set run.threads=2 ...]

For each strain rate, runs decks/<programme>.toml in memory (the same code path as `sdec run`,
packing cached) and reports the peak stress, the strain at the peak, steps, stepping wall time,
and the peak's change relative to the first rate (the quasistatic check: halving the rate of
decks/compression.toml must change the peak by less than 3 %).  Also the time step against the
critical step (issue: quasistatic cost).  One thread unless ``--set run.threads=N``.
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(__file__))

from _common import ROOT, record  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rates", default="1,0.5")
    ap.add_argument("--programme", default="compression")
    ap.add_argument("--set", dest="sets", action="append", default=[])
    args = ap.parse_args()
    from sdec_cli.deck import load_deck
    from sdec_cli.commands.runner import simulate

    rows, first = [], None
    for rate in (float(r) for r in args.rates.split(",")):
        deck = load_deck(ROOT / "decks" / f"{args.programme}.toml",
                         ["run.threads=1", f"loading.strain_rate={rate}"] + args.sets)
        t0 = time.perf_counter()
        s = simulate(deck)
        total = time.perf_counter() - t0
        res, run = s["result"], s["run"]
        first = first or res["peak_stress_Pa"]
        rows.append([args.programme, run["threads"], rate, res["peak_stress_Pa"] / 1e6, res["strain_at_peak"],
                     100 * (res["peak_stress_Pa"] / first - 1), run["steps"],
                     run["stepping_wall_time_s"], total, run["link_updates_per_s"] / 1e6,
                     s["time_step"]["fraction_of_critical"], res.get("post_peak", "")])
    record(f"Quasistatic {args.programme} (bench_quasistatic.py)",
           ["programme", "threads", "rate 1/s", "peak MPa", "strain at peak", "peak change %", "steps",
            "stepping s", "total s", "M link-upd/s", "dt / dt_crit", "post-peak"], rows)


if __name__ == "__main__":
    main()
