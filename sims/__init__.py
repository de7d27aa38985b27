"""Simulations: scenarios, the closed loop, metrics, recordings and the `orthosim` command line.

Public API (imported lazily so that `orthosim --version` stays fast):
`run_scenario`, `RunResult`, `load_scenario`, `Scenario`, `ScenarioError`, `builtin_names`.
"""

_EXPORTS = {
    "run_scenario": "orthosim.sims.engine.api", "RunResult": "orthosim.sims.engine.api",
    "load_scenario": "orthosim.sims.input.scenario", "Scenario": "orthosim.sims.input.scenario",
    "ScenarioError": "orthosim.sims.input.scenario", "builtin_names": "orthosim.sims.input.scenario",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'orthosim.sims' has no attribute {name!r}")
