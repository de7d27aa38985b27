"""What writing the Rerun recording adds to the wall time of a 10 s paper-fig4 run, measured in one run.

Whole `run_scenario("paper-fig4", duration_s=10, out_dir=DIR)` calls — what `orthosim run` does — with
`rrd=True` and `rrd=False`, alternated (one warm-up pair not counted, then `--repeats` pairs); the
minimum of each is the figure least disturbed by other load on this shared 2-core machine:

    ratio = min wall(rrd=True) / min wall(rrd=False) − 1        (target < 10 %)

The rrd=True wall time holds everything the recording costs the caller: pose sampling in the loop,
starting the writer process (`sims/output/recording_writer.py`), handing the traces and poses over, and waiting
for the writer at the end. The breakdown lines come from the fastest rrd=True run: what the parent paid,
and the writer process's timeline (it imports rerun and warms up while the parent simulates, then logs
and saves once the data arrive, while the parent writes traces.csv).

    python benchmarks/recording_overhead.py [--duration 10] [--repeats 5]

The measurement is `orthosim.sims.workflows.perf.recording_overhead` (also in `orthosim bench`).
"""

from __future__ import annotations

import argparse

from orthosim.sims.workflows.perf import RECORDING_REPEATS
from orthosim.sims.workflows.perf import RECORDING_SCENARIO as SCENARIO
from orthosim.sims.workflows.perf import recording_overhead


def _ms(seconds: float | None) -> str:
    return "n/a" if seconds is None else f"{seconds * 1e3:.1f} ms"


def _s(seconds: float | None) -> str:
    return "n/a" if seconds is None else f"{seconds:.3f} s"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds (default 10)")
    ap.add_argument("--repeats", type=int, default=RECORDING_REPEATS,
                    help="counted pairs of runs (default %(default)s)")
    args = ap.parse_args()
    r = recording_overhead(args.duration, args.repeats)
    n_ticks, model, st = r["n_ticks"], r["model"], r["stats"]
    child = st.get("child") or {}
    write = child.get("write") or {}
    print(f"{SCENARIO}, {args.duration:g} s (+ settle): {n_ticks} ticks, {r['columns']} signal columns, "
          f"{r['frames']} 3D frames at {r['sampler'].display_rate_hz:.1f} Hz, {model.nbody} bodies; "
          f"{r['repeats']} alternating pairs of whole run_scenario calls (out_dir, traces.csv, metrics.json) "
          f"after a warm-up pair")
    for rrd, key in ((False, "without"), (True, "with")):
        walls, loops = r[f"walls_{key}"], r[f"loops_{key}"]
        print(f"run_scenario rrd={str(rrd):<5}: min {min(walls):.3f} s  (all: "
              + " ".join(f"{w:.3f}" for w in walls) + "; of which simulate: "
              + " ".join(f"{x:.3f}" for x in loops) + ")")
    ratio = r["ratio"]
    print(f"recording overhead ratio: {ratio:.4f} ({ratio:.2%} of the run; target < 10 %) "
          f"-> {'PASS' if ratio < 0.10 else 'FAIL'}")
    if r["other_cores"] is not None:
        print(f"other processes on this machine kept {r['other_cores']:.2f} of its {r['cpu_count']} cores "
              f"busy on average meanwhile" + ("" if r["other_cores"] < 0.2 else
                                              " (the figures above are disturbed: run again when it is quiet)"))
    print(f"what the run pays for the recording (fastest rrd=True run; writer: {r['mode']}"
          + (f", {st['fallback_reason']}" if st.get("fallback_reason") else "") + "):")
    print(f"  pose sampling in the loop:        {_ms(r['sample_s'])} "
          f"({r['sample_s'] / n_ticks * 1e6:.2f} µs per tick, replayed)")
    print(f"  starting the writer process:      {_ms(st.get('start_s'))}")
    print(f"  hand-over (model, traces, poses): {_ms(st.get('hand_over_s'))} in the run's thread at "
          f"{_s(st.get('hand_over_at_s'))}; the sender thread took {_ms(st.get('send_s'))} alongside")
    print(f"  waiting for the writer at the end: {_ms(st.get('wait_s'))} (from {_s(st.get('finish_at_s'))})")
    loop_with, loop_without = min(r["loops_with"]), min(r["loops_without"])
    print(f"  the loop itself (simulate, min):  {loop_with:.3f} s vs {loop_without:.3f} s without "
          f"({(loop_with - loop_without) * 1e3:+.0f} ms: pose sampling, and the writer process computing on "
          f"the other core at the same time)")
    if r["mode"] == "child":
        print(f"the writer process (times from its start): orthosim imported at {_s(child.get('hello_at_s'))}; "
              f"ready at {_s(child.get('ready_at_s'))} (import rerun {_ms(child.get('import_s'))}, warm-up "
              f"{_ms(child.get('warm_up_s'))}: {' + '.join(child.get('warm_up') or ['failed'])}); data in at {_s(child.get('data_at_s'))}; file complete at "
              f"{_s(child.get('done_at_s'))}; {child.get('cpu_s', float('nan')):.2f} s of CPU in all")
    stages = ", ".join(f"{k} {_ms(v)}" for k, v in write.items())
    print(f"  write_recording after the hand-over: {_ms(r['write_s'] or sum(write.values()))} ({stages}); "
          f"recording.rrd {r['size_mb']:.2f} MB")


if __name__ == "__main__":
    main()
