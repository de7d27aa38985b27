"""µs per mj_step of the bench model with the pneumatic plugin versus a native <motor> in its place.

The native variant is the same MjSpec with both plugin actuators replaced by motors on the same tendon
(and the plugin instance removed), so the difference is the plugin's own cost: its act_dot, force and
the six act states it adds to the integration. Further rows are the bench with a pneumatic line between
each valve and its chamber (docs/pneumatic.md, "Pneumatic lines"): the suggested forearm and waist lines
at the suggested segment count. All are timed in one run, interleaved, best of several repeats (the
minimum is the estimate least disturbed by other load on a shared machine), on the bench's own
integrator and timestep, with both valves held open (the chambers settle at supply and atmosphere). The
measurement is `orthosim.sims.workflows.perf.plugin_overhead` (its first row is also in `orthosim bench`).

    python benchmarks/plugin_overhead.py
"""

from orthosim.sims.workflows.perf import PLUGIN_REPEATS, PLUGIN_STEPS, plugin_overhead

#: name: (line_length m, line_diameter m, segments), docs/pneumatic.md "Pneumatic lines"
LINES = {"forearm line 0.3 m x 4 mm": (0.3, 4e-3, 24),
         "waist line 1.2 m x 4 mm": (1.2, 4e-3, 24)}


def with_line(length_m: float, diameter_m: float, segments: int):
    """An edit of the bench's MjSpec: a line of `segments` segments between each valve and its chamber."""

    def edit(spec) -> None:
        plugin = spec.plugins[0]
        plugin.config = {**plugin.config, "line_length": repr(length_m), "line_diameter": repr(diameter_m)}
        for act in spec.actuators:
            if act.plugin.active:
                act.actdim = 3 + 2 * segments

    return edit


def main() -> None:
    variants = {name: with_line(*line) for name, line in LINES.items()}
    r = plugin_overhead(PLUGIN_STEPS, PLUGIN_REPEATS, variants)
    p, n = r["plugin_us"], r["native_us"]
    print(f"bench model, {r['integrator']}, timestep {r['timestep_s']:g} s, best of {r['repeats']}")
    print(f"plugin : {p:.3f} µs per mj_step")
    print(f"native : {n:.3f} µs per mj_step")
    print(f"ratio  : {p / n:.3f} (plugin overhead {100 * (p / n - 1):+.1f} %)")
    for name, (_, _, segments) in LINES.items():
        t = r["variants_us"][name]
        print(f"{name}, {segments} segments : {t:.3f} µs per mj_step, ratio to native {t / n:.3f}")


if __name__ == "__main__":
    main()
