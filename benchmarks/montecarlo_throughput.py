"""Seconds per `orthosim montecarlo` run: the draws batched (`montecarlo._run_chunk`: one `batch.run_batch`,
each draw its own model) against the same draws one by one (`montecarlo._run_one`: `orthosim run` each),
in this one process on one thread, with the metrics of both compared.

    python benchmarks/montecarlo_throughput.py                       # 16 draws of tremor-severe, realistic
    python benchmarks/montecarlo_throughput.py --runs 32 --set world=ideal uncertainty.valve_tau=0.2

Both are warmed first (a 2-draw batch and a single run: numba's caches, imports). Each run includes its
orthosis-off baseline, as in `orthosim montecarlo`.
"""

from __future__ import annotations

import argparse
import sys
import time


def main(argv=None) -> int:
    from orthosim.sims.workflows.montecarlo import METRICS, _run_chunk, _run_one, draw_scenario
    from orthosim.sims.input.scenario import load_scenario

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="tremor-severe")
    ap.add_argument("--runs", type=int, default=16, help="draws (default 16)")
    ap.add_argument("--set", dest="overrides", nargs="+", default=["world=realistic"], metavar="KEY=VALUE",
                    help="scenario overrides (default world=realistic)")
    args = ap.parse_args(argv)
    scenario = load_scenario(args.scenario, args.overrides)
    draws = [draw_scenario(scenario, i) for i in range(args.runs)]
    _run_chunk([draw_scenario(scenario, args.runs + i) for i in range(2)])
    _run_one(draw_scenario(scenario, args.runs + 2))
    t0 = time.perf_counter()
    batched = _run_chunk(draws)
    t_batch = (time.perf_counter() - t0) / args.runs
    t0 = time.perf_counter()
    single = [_run_one(s) for s in draws]
    t_single = (time.perf_counter() - t0) / args.runs
    same = all(b.get(k) == s.get(k) for b, s in zip(batched, single) for k in METRICS)
    print(f"{args.scenario} {' '.join(args.overrides)}, {args.runs} draws, one process: one by one "
          f"{t_single:.2f} s per run, batched {t_batch:.2f} s per run ({t_single / t_batch:.1f}x); metrics "
          f"{'identical' if same else 'DIFFERENT'}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
