"""Host-side particle sets: pellets (one-sphere bodies) and clumps, before padding.

A ``ParticleSet`` is one batch member's bodies and their spheres in numpy. Pellets and clumps
are built with ``pellets`` and ``clumps`` and joined with ``+`` (a mixture is one set).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PELLET = 0


@dataclass
class ParticleSet:
    pos: np.ndarray  # [Nb, 3]
    quat: np.ndarray  # [Nb, 4]
    vel: np.ndarray  # [Nb, 3]
    angvel: np.ndarray  # [Nb, 3] world frame
    material: np.ndarray  # [Nb] material names (str)
    volume: np.ndarray  # [Nb]
    inertia_unit: np.ndarray  # [Nb, 3] principal moments per unit density
    kind: np.ndarray  # [Nb] 0 = pellet, k >= 1 = clump of template k - 1
    sphere_body: np.ndarray  # [S]
    sphere_offset: np.ndarray  # [S, 3] body frame
    sphere_radius: np.ndarray  # [S]

    @property
    def n_bodies(self) -> int:
        return len(self.pos)

    @property
    def n_spheres(self) -> int:
        return len(self.sphere_radius)

    @property
    def is_spheres_only(self) -> bool:
        return bool(np.all(self.kind == PELLET))

    def __add__(self, other: ParticleSet) -> ParticleSet:
        cat = np.concatenate
        return ParticleSet(
            pos=cat([self.pos, other.pos]), quat=cat([self.quat, other.quat]),
            vel=cat([self.vel, other.vel]), angvel=cat([self.angvel, other.angvel]),
            material=cat([self.material, other.material]),
            volume=cat([self.volume, other.volume]),
            inertia_unit=cat([self.inertia_unit, other.inertia_unit]),
            kind=cat([self.kind, other.kind]),
            sphere_body=cat([self.sphere_body, other.sphere_body + self.n_bodies]),
            sphere_offset=cat([self.sphere_offset, other.sphere_offset]),
            sphere_radius=cat([self.sphere_radius, other.sphere_radius]),
        )

    def sphere_centres(self) -> np.ndarray:
        """[S, 3] world positions of the spheres (host)."""
        from scipy.spatial.transform import Rotation

        q = self.quat[self.sphere_body]
        rot = Rotation.from_quat(np.concatenate([q[:, 1:], q[:, :1]], axis=1))
        return self.pos[self.sphere_body] + rot.apply(self.sphere_offset)


def _vec3(x, n, name):
    a = np.zeros((n, 3)) if x is None else np.asarray(x, float)
    a = np.broadcast_to(a, (n, 3)).copy()
    if not np.all(np.isfinite(a)):
        raise ValueError(f"particles.{name}: non-finite values")
    return a


def pellets(positions, radii, material: str, velocities=None, angular_velocities=None
            ) -> ParticleSet:
    """Spheres as one-sphere bodies. positions [n, 3], radii [n] or scalar."""
    pos = np.asarray(positions, float).reshape(-1, 3)
    n = len(pos)
    r = np.broadcast_to(np.asarray(radii, float), (n,)).copy()
    if np.any(~(r > 0)):
        raise ValueError(f"particles.radii must be > 0, got min {r.min() if n else None!r}")
    if not np.all(np.isfinite(pos)):
        raise ValueError("particles.positions: non-finite values")
    vol = 4.0 / 3.0 * np.pi * r**3
    return ParticleSet(
        pos=pos, quat=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
        vel=_vec3(velocities, n, "velocities"), angvel=_vec3(angular_velocities, n,
                                                             "angular_velocities"),
        material=np.full(n, material, dtype=object), volume=vol,
        inertia_unit=np.repeat((0.4 * r * r * vol)[:, None], 3, axis=1),
        kind=np.zeros(n, int), sphere_body=np.arange(n), sphere_offset=np.zeros((n, 3)),
        sphere_radius=r,
    )


def clumps(positions, quats, templates, template_ids, material: str, velocities=None,
           angular_velocities=None) -> ParticleSet:
    """Rigid clumps. ``templates``: objects with ``centres`` [n,3] (principal body frame, COM at
    the origin), ``radii`` [n], ``volume`` and ``inertia_per_density`` [3], already scaled.
    template_ids [Nb] picks the template of each body."""
    pos = np.asarray(positions, float).reshape(-1, 3)
    n = len(pos)
    ids = np.broadcast_to(np.asarray(template_ids, int), (n,))
    q = np.asarray(quats, float).reshape(n, 4)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    body, off, rad = [], [], []
    for b, k in enumerate(ids):
        t = templates[k]
        body.append(np.full(len(t.radii), b))
        off.append(np.asarray(t.centres, float))
        rad.append(np.asarray(t.radii, float))
    return ParticleSet(
        pos=pos, quat=q, vel=_vec3(velocities, n, "velocities"),
        angvel=_vec3(angular_velocities, n, "angular_velocities"),
        material=np.full(n, material, dtype=object),
        volume=np.array([templates[k].volume for k in ids], float),
        inertia_unit=np.array([templates[k].inertia_per_density for k in ids], float),
        kind=ids + 1, sphere_body=np.concatenate(body), sphere_offset=np.concatenate(off),
        sphere_radius=np.concatenate(rad),
    )
