"""One step and its integration: the batched step recipe (``step``), the sphere-sphere
force stage (``forces``), the integrators (``integrate``), rotations (``rotation``), short
rollouts (``rollout``) and the time-step policy (``timestep``).

Its names are resolved on first use (``jaxdem.lazy``).
"""

from __future__ import annotations

from jaxdem.lazy import exports

MODULES = ("step", "forces", "integrate", "rotation", "rollout", "timestep")
_WHERE = {
    "Col": "forces",
    "angular_velocity": "rotation",
    "body_loads": "forces",
    "check_finite": "step",
    "check_no_overflow": "rollout",
    "choose_time_step": "timestep",
    "compute_forces": "step",
    "contact_mass": "forces",
    "drift": "integrate",
    "free_rotation": "rotation",
    "kick": "integrate",
    "live": "step",
    "lose": "step",
    "make_batched_step": "step",
    "members_rayleigh_step": "timestep",
    "model_axes": "step",
    "pair_forces": "forces",
    "place_spheres": "step",
    "prime_forces": "rollout",
    "qmul": "rotation",
    "rayleigh_time_step": "timestep",
    "rebuild": "step",
    "rollout": "rollout",
    "rotate": "rotation",
    "rotate_inv": "rotation",
    "sphere_kinematics": "forces",
    "sphere_positions": "integrate",
    "sphere_table": "forces",
    "spin": "rotation",
    "to_rows": "forces",
    "touching_slots": "forces",
    "type_tables": "forces",
    "wall_forces": "forces",
    "worst_overlap": "forces",
}

__getattr__, __all__ = exports(__name__, MODULES, _WHERE)
