"""The hopper-discharge rig of the paper (Fig. 4, 6-8) as jaxdem triangle-mesh walls.

One shape family at every scale: a square bin on a pyramidal frustum down to a square outlet
closed by a valve plate (removed at ``t_open``); below it, at drop ``H`` (outlet to plate top),
a collection plate on the bench scale with a ledge at each open x end; two vertical windows
(planes of constant y: acrylic panes with wooden frame posts at their x ends) confining the
heap front and back; and a container (floor, optional side walls) catching the spill.

Frame: z up, the plate's top surface at z = 0, the hopper axis at (``axis_x``, 0); the
paper's contour frame puts the heap centre at x = 0.25 m, so ``full`` uses ``axis_x = 0.25``.
A rig can be translated by ``offset`` so several drop heights share one batch (walls are
shared by a batch; each member's particles are placed at its own copy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from experiments.kpis import BenchScale
from jaxdem.walls import primitives as pr
from jaxdem.walls.geometry import Wall

PARTS = ("hopper", "valve", "plate", "ledges", "panes", "frames", "container")


@dataclass(frozen=True)
class HopperGeometry:
    """Square hopper [m]: bin half-width, outlet half-width, frustum and bin heights."""

    half_bin: float
    half_outlet: float
    cone_height: float  # outlet -> top of the frustum
    bin_height: float  # vertical walls above the frustum (includes the virtual fill volume)

    def half_width(self, dz: np.ndarray) -> np.ndarray:
        """[n] inner half-width at heights ``dz`` [n] above the outlet."""
        s = np.clip(np.asarray(dz, float) / self.cone_height, 0.0, 1.0)
        return self.half_outlet + s * (self.half_bin - self.half_outlet)

    @property
    def wall_angle_deg(self) -> float:
        """Frustum wall angle from the horizontal."""
        return math.degrees(math.atan2(self.cone_height, self.half_bin - self.half_outlet))

    def volume_below(self, dz: float) -> float:
        """Inner volume [m^3] between the outlet and ``dz`` above it."""
        c = min(dz, self.cone_height)
        a0, a1 = 2 * self.half_outlet, 2 * float(self.half_width(c))
        cone = c / 3.0 * (a0 * a0 + a1 * a1 + a0 * a1)
        return cone + max(dz - self.cone_height, 0.0) * (2 * self.half_bin) ** 2

    def level_of(self, volume: float) -> float:
        """Height above the outlet [m] that ``volume`` [m^3] fills (bisection); inf if over."""
        top = self.cone_height + self.bin_height
        if volume > self.volume_below(top):
            return math.inf
        lo, hi = 0.0, top
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if self.volume_below(mid) < volume else (lo, mid)
        return hi


@dataclass(frozen=True)
class BenchGeometry:
    """Plate, ledges, windows and container [m] (plate top at z = 0)."""

    plate_x: tuple[float, float]
    window_gap: float  # y distance between the two windows; the plate spans it
    window_x: tuple[float, float]
    window_height: float
    frame_width: float = 0.0  # wooden posts at each x end of a window (hidden strips)
    ledge_width: float = 0.0  # strip beyond each x end of the plate, on the scale
    ledge_drop: float = 0.0  # ledge top below the plate top
    floor_z: float = -0.2
    floor_half: tuple[float, float] = (0.5, 0.5)  # container floor half-size (x, y)
    container_height: float = 0.0  # side walls of the container (0: floor only)

    @property
    def plate_y(self) -> tuple[float, float]:
        return (-0.5 * self.window_gap, 0.5 * self.window_gap)


@dataclass(frozen=True)
class Rig:
    """The rig at one scale; ``materials`` maps each part in ``PARTS`` to a material name."""

    hopper: HopperGeometry
    bench: BenchGeometry
    axis_x: float = 0.0
    materials: dict[str, str] = field(default_factory=lambda: dict.fromkeys(PARTS, "steel"))
    # model extensions (experiments.extensions): the hopper and valve axis offset in x from
    # its nominal ``axis_x`` (the bench stays; shared by a batch, as walls are), and the time
    # over which the valve slides out in +x from t_open (0: removed at t_open; per member,
    # as the motion of walls is)
    hopper_dx: float = 0.0
    valve_time: float = 0.0

    # ---- derived ----------------------------------------------------------------------
    def hopper_x(self, offset: float = 0.0) -> float:
        """x of the hopper axis in the rig copy at ``offset`` (misalignment included)."""
        cx = self.axis_x + offset
        return cx + self.hopper_dx if self.hopper_dx else cx

    def top_z(self, H: float) -> float:
        return H + self.hopper.cone_height + self.hopper.bin_height

    def spacing(self) -> float:
        """x distance between copies of the rig in one batch (no wall of one reaches another)."""
        b = self.bench
        reach = max(b.floor_half[0], abs(b.window_x[0] - self.axis_x),
                    abs(b.window_x[1] - self.axis_x), self.hopper.half_bin)
        return 2.0 * reach + 1.0

    def bench_scale(self) -> BenchScale:
        """What the bench scale weighs (KPI 2): plate and ledges up to the window top."""
        b = self.bench
        return BenchScale.plate_with_ledges(
            b.plate_x, b.plate_y, 0.0, b.window_height, b.ledge_width,
            -b.ledge_drop if b.ledge_width > 0 else None)

    def inside_hopper(self, H: float, offset: float = 0.0):
        """Predicate (points [m, 3], margin: scalar or [m]) -> [m] bool: inside the hopper by
        ``margin`` (a sphere of that radius at the point does not cut a wall)."""
        h = self.hopper

        def inside(p: np.ndarray, margin: float | np.ndarray) -> np.ndarray:
            dz = p[:, 2] - H
            half = h.half_width(dz) - margin / np.cos(np.radians(90 - h.wall_angle_deg))
            # a sphere reaching below the frustum top is bounded by the (extended) sloped wall
            half = np.where(dz >= h.cone_height + margin, h.half_bin - margin, half)
            return ((dz >= margin) & (np.abs(p[:, 0] - self.hopper_x(offset)) <= half)
                    & (np.abs(p[:, 1]) <= half) & (p[:, 2] <= self.top_z(H) - margin))
        return inside

    # ---- walls ------------------------------------------------------------------------
    def valve_motion(self, t_open: float) -> dict:
        """The valve's ``Wall`` motion: removed at ``t_open``, or (``valve_time`` > 0) sliding
        out in +x by the outlet width at constant speed from ``t_open`` to ``t_open +
        valve_time`` and removed then, so the opening grows linearly from nothing. Every
        motion field is given, so that it can replace another member's valve motion."""
        if not self.valve_time > 0:
            return {"velocity": (0.0, 0.0, 0.0), "move_from": 0.0, "move_until": math.inf,
                    "remove_at": t_open}
        end = t_open + self.valve_time
        return {"velocity": (2.0 * self.hopper.half_outlet / self.valve_time, 0.0, 0.0),
                "move_from": t_open, "move_until": end, "remove_at": end}

    def walls(self, H: float, t_open: float, offset: float = 0.0, tag: str = "") -> list[Wall]:
        """The rig's walls with the outlet ``H`` above the plate, shifted by ``offset`` in x."""
        h, b, m = self.hopper, self.bench, self.materials
        cx, hx = self.axis_x + offset, self.hopper_x(offset)
        ox = (lambda r: (r[0] + offset, r[1] + offset))  # noqa: E731
        div = max(1, round(2 * h.half_bin / 0.25))  # keep triangles shorter than ~0.25 m
        out = [
            Wall("hopper" + tag, pr.hopper(h.half_bin, h.half_outlet, H, H + h.cone_height,
                                           self.top_z(H), centre=(hx, 0.0), divisions=div),
                 m["hopper"]),
            Wall("valve" + tag, pr.plate_z((hx - h.half_outlet, hx + h.half_outlet),
                                           (-h.half_outlet, h.half_outlet), H),
                 m["valve"], **self.valve_motion(t_open)),
            Wall("plate" + tag, pr.plate_z(ox(b.plate_x), b.plate_y, 0.0), m["plate"]),
        ]
        y0, y1 = b.plate_y
        wx0, wx1 = ox(b.window_x)
        f = b.frame_width
        for y, side in ((y0, "front"), (y1, "back")):
            out.append(Wall(f"pane_{side}{tag}", pr.plate_y((wx0 + f, wx1 - f),
                                                            (0.0, b.window_height), y),
                            m["panes"]))
            if f > 0:
                for k, xr in enumerate(((wx0, wx0 + f), (wx1 - f, wx1))):
                    out.append(Wall(f"frame_{side}{k}{tag}",
                                    pr.plate_y(xr, (0.0, b.window_height), y), m["frames"]))
        if b.ledge_width > 0:
            px0, px1 = ox(b.plate_x)
            z = -b.ledge_drop
            for k, xr in enumerate(((px0 - b.ledge_width, px0), (px1, px1 + b.ledge_width))):
                out.append(Wall(f"ledge{k}{tag}", pr.plate_z(xr, b.plate_y, z), m["ledges"]))
        fx, fy = b.floor_half
        lo = (cx - fx, -fy, b.floor_z)
        if b.container_height > 0:
            hi = (cx + fx, fy, b.floor_z + b.container_height)
            out.append(Wall("container" + tag, pr.box(lo, hi, open_top=True, divisions=4),
                            m["container"]))
        else:
            out.append(Wall("container" + tag, pr.plate_z((cx - fx, cx + fx), (-fy, fy),
                                                          b.floor_z, divisions=4),
                            m["container"]))
        return out


def beverloo_outlet(mass_flow: float, bulk_density: float, d_particle: float,
                    C: float = 0.58, k: float = 1.5, g: float = 9.81) -> float:
    """Side [m] of the square outlet of the same area as the circular Beverloo outlet.

    W = C rho_b sqrt(g) (D - k d)^(5/2) solved for D (mass_flow W [kg/s]); side = D sqrt(pi)/2.
    """
    D = (mass_flow / (C * bulk_density * math.sqrt(g))) ** 0.4 + k * d_particle
    return D * math.sqrt(math.pi) / 2.0
