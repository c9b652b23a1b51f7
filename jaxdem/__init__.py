"""jaxdem: a GPU-first, differentiable DEM simulator in JAX.

The public API, re-exported here:

* materials: ``Material``, ``Interaction``, ``ContactParams``, ``build_contact_params``
* particles and walls: ``pellets``, ``clumps``, ``ParticleSet``, ``Wall``, ``primitives``
* building and running: ``SimConfig``, ``build``, ``Simulation``, ``RunResult``, ``Capacities``
* buffer sizes from a scenario, before any fill: ``SizeHint``, ``sizing`` (``estimate``)
* scenario files: ``load_scenario``, ``parse_scenario``, ``ScenarioError``, ``run_scenario``
* the model/state pytrees: ``Model``, ``State``, ``ContactLaw``
* ``compile_cache``: JAX's persistent compilation cache (``compile_cache.enable()``)
"""

__version__ = "0.1.0"

import importlib

from jaxdem.driver import xla_flags

xla_flags.apply_if_requested()

# Resolved on first use (PEP 562): ``import jaxdem`` stays light, so commands that do not
# simulate (``jaxdem rsm ...``) do not pay for importing JAX and jax-md.
_WHERE = {
    "compile_cache": "driver", "observers": "driver", "primitives": "walls", "sizing": "setup",
    "ContactLaw": "contact.law", "ContactParams": "setup.materials",
    "Interaction": "setup.materials", "Material": "setup.materials",
    "build_contact_params": "setup.materials", "Capacities": "model", "Model": "model",
    "ParticleSet": "setup.particles", "clumps": "setup.particles",
    "pellets": "setup.particles", "RunResult": "driver.run", "Simulation": "driver.run",
    "run_scenario": "driver.runner", "ScenarioError": "setup.scenario",
    "load_scenario": "setup.scenario", "parse_scenario": "setup.scenario", "State": "state",
    "SimConfig": "setup.build", "build": "setup.build", "Wall": "walls.geometry",
    "SizeHint": "setup.sizing",
}


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module 'jaxdem' has no attribute {name!r}")
    return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)


__all__ = [
    "Capacities",
    "ContactLaw",
    "ContactParams",
    "Interaction",
    "Material",
    "Model",
    "ParticleSet",
    "RunResult",
    "ScenarioError",
    "SimConfig",
    "Simulation",
    "SizeHint",
    "State",
    "Wall",
    "__version__",
    "build",
    "build_contact_params",
    "clumps",
    "compile_cache",
    "load_scenario",
    "observers",
    "parse_scenario",
    "pellets",
    "primitives",
    "run_scenario",
    "sizing",
]
