"""Closest point on a triangle to a point, with the Voronoi region it lies in.

Ericson, Real-Time Collision Detection, section 5.1.5, written for one point and one
triangle. The region tells which feature (face, edge or vertex) the contact is with, which
the wall code uses to count a contact across shared edges and vertices exactly once.
"""

from __future__ import annotations

import jax.numpy as jnp

FACE, VERT_A, VERT_B, VERT_C, EDGE_AB, EDGE_BC, EDGE_CA = range(7)


def _div(num, den):
    ok = den != 0
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), 0.0)


def closest_point_triangle(p, a, b, c):
    """Closest point to p [3] on triangle (a, b, c) [3] each.

    Returns (point [3], region int) with region one of FACE, VERT_*, EDGE_*.
    """
    ab, ac = b - a, c - a
    ap, bp, cp = p - a, p - b, p - c
    d1, d2 = jnp.dot(ab, ap), jnp.dot(ac, ap)
    d3, d4 = jnp.dot(ab, bp), jnp.dot(ac, bp)
    d5, d6 = jnp.dot(ab, cp), jnp.dot(ac, cp)
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4

    in_a = (d1 <= 0) & (d2 <= 0)
    in_b = (d3 >= 0) & (d4 <= d3)
    in_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    in_c = (d6 >= 0) & (d5 <= d6)
    in_ca = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    in_bc = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)

    total = va + vb + vc
    face = a + ab * _div(vb, total) + ac * _div(vc, total)
    on_ab = a + ab * _div(d1, d1 - d3)
    on_ca = a + ac * _div(d2, d2 - d6)
    on_bc = b + (c - b) * _div(d4 - d3, (d4 - d3) + (d5 - d6))

    # Ericson's tests are ordered: the first region that matches wins.
    point, region = face, jnp.int32(FACE)
    for cond, pt, reg in (
        (in_bc, on_bc, EDGE_BC),
        (in_ca, on_ca, EDGE_CA),
        (in_c, c, VERT_C),
        (in_ab, on_ab, EDGE_AB),
        (in_b, b, VERT_B),
        (in_a, a, VERT_A),
    ):
        point = jnp.where(cond, pt, point)
        region = jnp.where(cond, jnp.int32(reg), region)
    return point, region
