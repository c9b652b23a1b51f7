"""Setting up a system: materials and their pair parameters, particle sets (spheres and clumps),
size classes, packings and fills, buffer sizes from a scenario (``sizing``), scenario files,
and ``build`` (particle sets + walls + config -> ``Model``, ``State``, ``BuildInfo``).

Its names are resolved on first use (``jaxdem.lazy``).
"""

from __future__ import annotations

from jaxdem.lazy import exports

MODULES = ("build", "particles", "materials", "size_classes", "packing", "fill", "initial",
           "sizing", "scenario")
_WHERE = {
    "BodyShapes": "packing",
    "BuildInfo": "build",
    "ClassLists": "size_classes",
    "ClassSearch": "size_classes",
    "ContactParams": "materials",
    "Estimate": "sizing",
    "Interaction": "materials",
    "Material": "materials",
    "Output": "scenario",
    "PackingError": "packing",
    "ParticleSet": "particles",
    "Scenario": "scenario",
    "ScenarioError": "scenario",
    "SimConfig": "build",
    "SizeClasses": "size_classes",
    "SizeHint": "sizing",
    "build": "build",
    "build_contact_params": "materials",
    "bytes_before_build": "sizing",
    "candidate_work": "size_classes",
    "cell_capacity": "size_classes",
    "choose_threshold": "size_classes",
    "clumps": "particles",
    "conflicts": "packing",
    "damping_beta": "materials",
    "default_skin": "sizing",
    "describe": "size_classes",
    "device_memory": "sizing",
    "effective_shear": "materials",
    "effective_youngs": "materials",
    "estimate": "sizing",
    "initial_state": "initial",
    "lattice_fill": "fill",
    "layered_fill": "packing",
    "load_scenario": "scenario",
    "measured_work": "size_classes",
    "member_bytes": "sizing",
    "memory_shortfall": "sizing",
    "missing_pairs": "materials",
    "parse_scenario": "scenario",
    "pellets": "particles",
    "plan_classes": "size_classes",
    "random_quaternions": "packing",
    "reduced": "materials",
    "sample_sizes": "fill",
    "size_classes": "packing",
}

__getattr__, __all__ = exports(__name__, MODULES, _WHERE)
