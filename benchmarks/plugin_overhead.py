"""µs per mj_step of the bench model with the pneumatic plugin versus a native <motor> in its place.

The native variant is the same MjSpec with both plugin actuators replaced by motors on the same tendon
(and the plugin instance removed), so the difference is the plugin's own cost: its act_dot, force and
the six act states it adds to the integration. Both are timed in one run, interleaved, best of several
repeats (the minimum is the estimate least disturbed by other load on a shared machine), on the bench's
own integrator and timestep. The measurement is `orthosim.sims.perf.plugin_overhead` (also in
`orthosim bench`).

    python benchmarks/plugin_overhead.py
"""

from orthosim.sims.perf import PLUGIN_REPEATS, PLUGIN_STEPS, plugin_overhead


def main() -> None:
    r = plugin_overhead(PLUGIN_STEPS, PLUGIN_REPEATS)
    p, n = r["plugin_us"], r["native_us"]
    print(f"bench model, {r['integrator']}, timestep {r['timestep_s']:g} s, best of {r['repeats']}")
    print(f"plugin : {p:.3f} µs per mj_step")
    print(f"native : {n:.3f} µs per mj_step")
    print(f"ratio  : {p / n:.3f} (plugin overhead {100 * (p / n - 1):+.1f} %)")


if __name__ == "__main__":
    main()
