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

from . import xla_flags

xla_flags.apply_if_requested()

# Resolved on first use (PEP 562): ``import jaxdem`` stays light, so commands that do not
# simulate (``jaxdem rsm ...``) do not pay for importing JAX and jax-md.
_WHERE = {
    "compile_cache": None, "observers": None, "primitives": None,
    "ContactLaw": "contact.law", "ContactParams": "materials", "Interaction": "materials",
    "Material": "materials", "build_contact_params": "materials", "Capacities": "model",
    "Model": "model", "ParticleSet": "particles", "clumps": "particles",
    "pellets": "particles", "RunResult": "run", "Simulation": "run",
    "run_scenario": "runner", "ScenarioError": "scenario", "load_scenario": "scenario",
    "parse_scenario": "scenario", "State": "state", "SimConfig": "system", "build": "system",
    "Wall": "walls", "SizeHint": "sizing", "sizing": None,
}


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module 'jaxdem' has no attribute {name!r}")
    module = _WHERE[name]
    if module is None:
        return importlib.import_module(f".{name}", __name__)
    return getattr(importlib.import_module(f".{module}", __name__), name)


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
