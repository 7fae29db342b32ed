"""Wheel geometries as trimesh meshes, their inertia about the axle, and the closed forms.

Every wheel is a watertight mesh in metres with its axle along +z through the origin
and its centre of mass at the origin. Circles are regular polygons inscribed in their
circle (vertices on it), `sections` sides per full turn.

Polygon error (the mesh against the closed forms). An N-gon inscribed in radius R
is N isosceles triangles of apex β = 2π/N and apothem a = R cos(β/2). Its area is
A_N = (N/2) R² sin β, so A_N/(πR²) = N sin(2π/N)/(2π). Its polar moment of area about
the centre is J_N = N ∫_{−β/2}^{β/2} ∫_0^{a/cos φ} r³ dr dφ = N (a⁴/2)(t + t³/3),
t = tan(β/2), i.e. J_N = (N R⁴/4) sin β (c² + s²/3) with c, s = cos, sin(π/N); so
J_N/(πR⁴/2) = [N sin(2π/N)/(2π)]·(1 − (2/3) sin²(π/N)). At a fixed mass the density
absorbs the area ratio and I_mesh/I_closed = J_N/(A_N R²/2) = 1 − (2/3) sin²(π/N)
(≈ 1 − (2/3)(π/N)², 1.6e-3 low at N = 64): the same factor for a disk (½MR²) and an
annulus with both circles N-gons (½M(R₁² + R₂²)), since J/A is then (R₁² + R₂²)/2
times it. At a fixed density both ratios multiply. A polygon with unequal sides, none
longer than 2π/N of turn, lies between the N-gon and the circle.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..params import ParameterError, check_integer, check_number
from .extrude import spoked_mesh

if TYPE_CHECKING:                     # trimesh is imported where a mesh is built
    from trimesh import Trimesh

SHAPES = ("disk", "rim", "spoked", "mesh")


def area_factor(sections: int) -> float:
    """A_N/(πR²) of an inscribed N-gon: N sin(2π/N)/(2π)."""
    return sections * math.sin(2 * math.pi / sections) / (2 * math.pi)


def inertia_factor(sections: int) -> float:
    """I_mesh/I_closed at a fixed mass for an N-gon disk or annulus: 1 − (2/3) sin²(π/N)."""
    return 1.0 - (2.0 / 3.0) * math.sin(math.pi / sections) ** 2


def disk_inertia(mass: float, radius: float) -> float:
    """Solid disk about its axis, ½MR² (kg m²)."""
    return 0.5 * mass * radius**2


def annulus_inertia(mass: float, inner_radius: float, radius: float) -> float:
    """Annulus (thick ring) about its axis, ½M(R₁² + R₂²) (kg m²)."""
    return 0.5 * mass * (inner_radius**2 + radius**2)


def hoop_inertia(mass: float, radius: float) -> float:
    """Thin hoop about its axis, MR² (kg m²). An annulus of mean radius R and radial
    width Δ has ½M(R₁² + R₂²) = M(R² + Δ²/4): relative excess (Δ/2R)² over MR²."""
    return mass * radius**2


@dataclass(frozen=True, eq=False)
class Wheel:
    """A wheel design: its mesh (m, axle +z, centre of mass at the origin) and mass."""

    shape: str
    mesh: Trimesh
    mass: float                   #: kg
    dims: dict = field(default_factory=dict)   #: the dimensions used, m (and counts)
    closed_form: float = math.nan  #: kg m², the ideal (circular) shape at this mass
    closed_form_name: str = ""
    polygon_factor: float = 1.0    #: expected I_mesh/closed_form from the polygons alone

    @property
    def volume(self) -> float:
        """m³"""
        return float(self.mesh.volume)

    @property
    def density(self) -> float:
        """kg/m³"""
        return self.mass / self.volume

    @property
    def inertia(self) -> float:
        """Moment of inertia about the axle (z through the centre of mass) from trimesh, kg m²."""
        return axle_inertia(self.mesh, self.mass)


def axle_inertia(mesh, mass: float) -> float:
    """I_zz about the z axis through the mesh's centre of mass for a total `mass` (kg m²)."""
    unit = mesh.copy()
    unit.density = 1.0 / mesh.volume              # trimesh's default density is 1 kg/m³
    return float(mass * unit.moment_inertia[2, 2])


def _positive(name: str, value, *, unit: str = "m", allow_zero: bool = False) -> float:
    return check_number(name, value, 0.0, math.inf, low_open=not allow_zero, unit=unit)


def _mass(mass, density, volume: float) -> float:
    if (mass is None) == (density is None):
        raise ParameterError("give exactly one of mass (kg) and density (kg/m^3)")
    if mass is not None:
        return _positive("mass", mass, unit="kg")
    return _positive("density", density, unit="kg/m^3") * volume


def _sections(sections) -> int:
    return check_integer("sections", sections, 8, 4096)


def disk(*, radius: float, thickness: float = 0.03, mass: float | None = None,
         density: float | None = None, sections: int = 128) -> Wheel:
    """Solid disk of `radius` and axial `thickness` (m); mass (kg) or density (kg/m³)."""
    import trimesh
    r, h, n = _positive("radius", radius), _positive("thickness", thickness), _sections(sections)
    mesh = trimesh.creation.cylinder(radius=r, height=h, sections=n)
    m = _mass(mass, density, mesh.volume)
    return Wheel("disk", mesh, m, {"radius": r, "thickness": h, "sections": n},
                 disk_inertia(m, r), "1/2 M R^2", inertia_factor(n))


def rim(*, radius: float, rim_width: float = 0.03, thickness: float = 0.03,
        mass: float | None = None, density: float | None = None, sections: int = 128) -> Wheel:
    """Annulus (rim, hoop): outer `radius`, radial `rim_width`, axial `thickness` (m)."""
    import trimesh
    r, w, h, n = (_positive("radius", radius), _positive("rim_width", rim_width),
                  _positive("thickness", thickness), _sections(sections))
    if w >= r:
        raise ParameterError(f"rim_width must be < radius = {r:g} m (got {w:g} m; use --shape disk)")
    mesh = trimesh.creation.annulus(r_min=r - w, r_max=r, height=h, sections=n)
    m = _mass(mass, density, mesh.volume)
    return Wheel("rim", mesh, m, {"radius": r, "rim_width": w, "inner_radius": r - w,
                                  "thickness": h, "sections": n},
                 annulus_inertia(m, r - w, r), "1/2 M (R1^2 + R2^2)", inertia_factor(n))


def spoked(*, radius: float, rim_width: float = 0.03, rim_thickness: float = 0.04,
           hub_radius: float = 0.04, hub_thickness: float = 0.04, bore_radius: float = 0.0,
           spokes: int = 6, spoke_width: float = 0.02, spoke_thickness: float = 0.015,
           mass: float | None = None, density: float | None = None, sections: int = 128) -> Wheel:
    """Rim + hub + `spokes` straight spokes, one material; all lengths in m.

    A spoke is the strip |y| < `spoke_width`/2 between the hub circle (radius r_h) and
    the rim's inner circle (R₁ = radius − rim_width); the parts may differ in axial
    thickness (all centred on the mid-plane). Closed form of the ideal (circular)
    shape: ρ[t_rim π(R⁴ − R₁⁴)/2 + t_hub π(r_h⁴ − r_b⁴)/2 + N t_spoke J_s], J_s the
    polar moment of a spoke (`_strip_polar`), ρ = M/V. The mesh replaces each circle
    by an inscribed polyline (sides ≤ 1.25·2π/sections of turn): second-order error.
    """
    R, rw, n = _positive("radius", radius), _positive("rim_width", rim_width), _sections(sections)
    t_r, t_h, t_s = (_positive(k, v) for k, v in (("rim_thickness", rim_thickness),
                     ("hub_thickness", hub_thickness), ("spoke_thickness", spoke_thickness)))
    rh, w = _positive("hub_radius", hub_radius), _positive("spoke_width", spoke_width)
    rb = _positive("bore_radius", bore_radius, allow_zero=True)
    check_integer("spokes", spokes, 2, 64, why="fewer than 2 leaves the wheel unbalanced")
    ri = R - rw
    if not rb < rh < ri:
        raise ParameterError(f"need bore_radius < hub_radius < radius - rim_width = {ri:g} m "
                             f"(got {rb:g}, {rh:g})")
    if not w < 2 * rh * math.sin(math.pi / spokes):
        raise ParameterError(f"spoke_width must be small enough for {spokes} spokes to fit on the "
                             f"hub of radius {rh:g} m (got {w:g} m)")
    mesh = spoked_mesh(R, ri, rh, rb, spokes, w, (t_r, t_h, t_s), n)
    m = _mass(mass, density, mesh.volume)
    a_s, j_s = (f(ri, w) - f(rh, w) for f in (_strip_area, _strip_polar))
    vols = np.array([math.pi * (R**2 - ri**2) * t_r, math.pi * (rh**2 - rb**2) * t_h,
                     spokes * a_s * t_s])
    rho = m / vols.sum()
    ideal = rho * (0.5 * math.pi * ((R**4 - ri**4) * t_r + (rh**4 - rb**4) * t_h)
                   + spokes * j_s * t_s)
    dims = {"radius": R, "rim_width": rw, "rim_thickness": t_r, "hub_radius": rh,
            "hub_thickness": t_h, "bore_radius": rb, "spokes": spokes, "spoke_width": w,
            "spoke_thickness": t_s, "sections": n}
    return Wheel("spoked", mesh, m, dims, ideal, "rim + hub + spokes", inertia_factor(n))


def _strip_area(r: float, w: float) -> float:
    """Area of {|y| < w/2, 0 < x < √(r² − y²)} (m²): y₀X₀ + r² asin(y₀/r), y₀ = w/2."""
    y0 = 0.5 * w
    return y0 * math.sqrt(r * r - y0 * y0) + r * r * math.asin(y0 / r)


def _strip_polar(r: float, w: float) -> float:
    """∫∫ (x² + y²) dA over the same region (m⁴): r²/3·area + (2/3)∫y²X dy, X = √(r² − y²),
    with ∫_{−y₀}^{y₀} y²X dy = y₀(2y₀² − r²)X₀/4 + (r⁴/4) asin(y₀/r)."""
    y0 = 0.5 * w
    x0 = math.sqrt(r * r - y0 * y0)
    k = y0 * (2 * y0 * y0 - r * r) * x0 / 4 + r**4 / 4 * math.asin(y0 / r)
    return r * r / 3 * _strip_area(r, w) + 2.0 / 3.0 * k


#: A mesh wider than this (m, after --scale) is taken for one in millimetres: exercise
#: flywheels are well under 1 m across, and a millimetre file of one is hundreds of "m".
MM_HINT_ACROSS_M = 5.0
#: The axle named must carry the mesh's largest principal moment of inertia (a wheel,
#: flatter than √3 times its radius, spins about its largest moment) to this fraction.
AXLE_MOMENT_TOL = 0.01


def units_hint(wheel: Wheel) -> str:
    """"" or, for a mesh wider than `MM_HINT_ACROSS_M`, the hint to give --scale 0.001."""
    across = wheel.dims.get("across_m", 0.0)
    if wheel.shape != "mesh" or not across > MM_HINT_ACROSS_M:
        return ""
    return f"the mesh is {across:.4g} m across: if it is in millimetres, give --scale 0.001"


def _check_axle(mesh, axis: str, path, *, explicit: bool) -> None:
    """The named axle against the mesh's principal axes (in the file's frame): refuse
    (ParameterError) when the largest moment is about another axis, or warn when the
    axis was named explicitly (--axis) and so is taken as given."""
    from ..errors import warn
    k = "xyz".index(axis)
    moments, vectors = mesh.principal_inertia_components, mesh.principal_inertia_vectors
    top = int(np.argmax(moments))
    about = float(mesh.moment_inertia[k, k])
    if about >= (1.0 - AXLE_MOMENT_TOL) * moments[top]:
        return
    v = np.abs(vectors[top])
    j = int(np.argmax(v))
    where = (f"about {'xyz'[j]}" if v[j] > math.cos(math.radians(5)) else
             f"about the direction ({', '.join(f'{c:.3g}' for c in vectors[top])}), not a coordinate axis")
    msg = (f"--axis {axis}: the mesh {path} has its largest moment of inertia {where} "
           f"({moments[top] / about:.3g} times the moment about {axis}), so its axle is not along {axis}")
    if explicit:
        warn(msg + "; kept as given")
        return
    fix = f"give --axis {'xyz'[j]}" if v[j] > math.cos(math.radians(5)) else "rotate the mesh so that its axle is x, y or z"
    raise ParameterError(f"{msg}: {fix} (or --axis {axis} to keep {axis})")


def from_mesh(path: str | Path, *, mass: float | None = None, density: float | None = None,
              axis: str | None = None, scale: float = 1.0) -> Wheel:
    """A user's mesh (STL/OBJ/PLY): the axle along its `axis` (default z) through its
    centre of mass.

    `scale` converts the file's units to m (0.001 for mm). Raises ParameterError when
    the file cannot be read or the mesh is not watertight (no defined volume/inertia),
    or when the axle is left at z but the mesh's largest principal moment of inertia is
    about another axis (`_check_axle`; a named --axis is kept, with a warning). Warns
    when the centre of mass is off the axle line (the mesh is re-centred onto it).
    """
    import trimesh
    from ..errors import warn
    path = Path(path)
    explicit = axis is not None
    axis = "z" if axis is None else axis
    if axis not in ("x", "y", "z"):
        raise ParameterError(f"axis must be x, y or z (got {axis!r})")
    s = _positive("scale", scale, unit="")
    try:
        mesh = trimesh.load(str(path), force="mesh")
    except Exception as err:  # trimesh raises many kinds
        raise ParameterError(f"mesh: cannot read {path}: {str(err).splitlines()[0] if str(err) else type(err).__name__}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ParameterError(f"mesh: {path} holds no triangle mesh")
    if not mesh.is_watertight:
        raise ParameterError(f"mesh: {path} is not watertight ({len(mesh.faces)} faces, open edges): "
                             "its volume and inertia are not defined")
    if not mesh.is_winding_consistent:
        raise ParameterError(f"mesh: {path} has inconsistent face winding: its volume is not defined")
    if mesh.volume < 0:
        mesh.invert()
    mesh.apply_scale(s)
    _check_axle(mesh, axis, path, explicit=explicit)
    k = "xyz".index(axis)
    off = float(np.hypot(*np.delete(mesh.center_mass, k)))
    across = float(np.max(mesh.extents))
    if off > 1e-6 * across:
        warn(f"mesh: {path} has its centre of mass {off:.4g} m off its {axis} axis: re-centred onto "
             "the axle (the wheel turns about the axis through its centre of mass)")
    swap = {"x": [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], "y": [[1, 0, 0], [0, 0, 1], [0, -1, 0]],
            "z": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}[axis]
    T = np.eye(4)
    T[:3, :3] = swap
    mesh.apply_transform(T)
    mesh.apply_translation(-mesh.center_mass)
    m = _mass(mass, density, mesh.volume)
    r = float(np.max(np.hypot(mesh.vertices[:, 0], mesh.vertices[:, 1])))
    return Wheel("mesh", mesh, m, {"file": str(path), "axis": axis, "scale": s, "radius": r,
                                   "across_m": across},
                 hoop_inertia(m, r), "M R_max^2 (upper bound)", math.nan)


BUILDERS: dict[str, Callable[..., Wheel]] = {"disk": disk, "rim": rim, "spoked": spoked, "mesh": from_mesh}


def build(shape: str, **params) -> Wheel:
    """`disk`, `rim`, `spoked` or `from_mesh` by name (`shape` in SHAPES) with its keywords."""
    if shape not in BUILDERS:
        raise ParameterError(f"shape must be one of {', '.join(SHAPES)} (got {shape!r})")
    return BUILDERS[shape](**params)


def solvable(shape: str) -> tuple[str, ...]:
    """What --solve may name for `shape`: mass, density and the builder's lengths (m)."""
    import inspect
    return ("mass", "density") + tuple(
        k for k, v in inspect.signature(BUILDERS[shape]).parameters.items()
        if v.kind == v.KEYWORD_ONLY and k not in ("mass", "density", "sections", "spokes", "axis"))


def check_solve(shape: str, solve: str) -> str:
    """ParameterError unless `solve` is in `solvable(shape)`."""
    valid = solvable(shape)
    if solve not in valid:
        raise ParameterError(f"--solve must be one of {', '.join(valid)} for --shape {shape} (got {solve!r})")
    return solve


def solve_for_target(shape: str, target: float, solve: str, **params) -> Wheel:
    """The wheel of `shape` whose axle inertia (trimesh) is `target` (kg m²), varying `solve`.

    solve = "mass" or "density": I is proportional to it, so one evaluation scales it.
    solve = a length keyword of the builder (radius, thickness, rim_width, ...): Brent's
    method on I(x) − target, bracketed by doubling/halving from the given (or default)
    value; relative tolerance 1e-13 on x. Raises ParameterError when no value reaches it.
    """
    import inspect
    target = _positive("target_inertia", target, unit="kg m^2")
    if shape not in BUILDERS:
        raise ParameterError(f"shape must be one of {', '.join(SHAPES)} (got {shape!r})")
    if solve in ("mass", "density"):
        unit_params = {**params, "mass": None, "density": None, solve: 1.0}
        base = build(shape, **unit_params)
        return build(shape, **{**unit_params, solve: target / base.inertia})
    check_solve(shape, solve)
    default = inspect.signature(BUILDERS[shape]).parameters[solve].default
    x0 = params.get(solve) or (default if isinstance(default, float) and default > 0 else 0.2)

    def f(x):
        try:
            return build(shape, **{**params, solve: x}).inertia - target
        except ParameterError:
            return None
    values = [(x0 * 2.0**k, f(x0 * 2.0**k)) for k in range(-12, 13)]
    values = [(x, v) for x, v in values if v is not None]
    for (xa, fa), (xb, fb) in zip(values, values[1:]):
        if fa == 0.0:
            return build(shape, **{**params, solve: xa})
        if fa * fb < 0:
            from scipy.optimize import brentq
            x = brentq(f, xa, xb, xtol=1e-15, rtol=1e-13)
            return build(shape, **{**params, solve: x})
    span = (min(v for _, v in values) + target, max(v for _, v in values) + target) if values else None
    reach = f"; it stays within [{span[0]:.4g}, {span[1]:.4g}] kg m^2" if span else ""
    raise ParameterError(f"target_inertia = {target:g} kg m^2 cannot be reached by changing {solve} "
                         f"of the {shape} wheel{reach}")
