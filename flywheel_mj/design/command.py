"""``flywheel-mj design``: a wheel from its geometry → inertia, MuJoCo model, config, picture.

    flywheel-mj design --shape spoked --mass 9 --radius 0.2 [--spokes 6 ...] [--out DIR]
    flywheel-mj design --shape disk --mass 9 --target-inertia 0.18      # solves the radius
    flywheel-mj design --shaft-diameter 0.04 --strap-thickness 0.0015 --strap-length 0.746
    flywheel-mj design --cone-radii 0.02 0.01 --strap-length 0.5 [--shape ... for the wheel too]

Writes into DIR (default out/design, all or nothing): wheel.stl (the mesh), wheel.xml
(the device model with the mesh as the wheel, inertia="exact"), config.toml (the
device with the wheel's inertia, for ``flywheel-mj simulate --config``), wheel.png and
design.json. With the drum's options (a shaft and a strap winding on itself, or a cone's two
radii: `flywheel_mj.design.drum`) it prints R_w, θ_end and the mass felt at the handle over the
pull, and config.toml carries the drum (mode = strap); without --shape only the drum is
designed (config.toml and design.json; the wheel's inertia from --config).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from ..errors import warn
from ..params import ParameterError

#: Option → (builder keyword, the shapes it applies to).
GEOMETRY = {
    "radius": ("disk", "rim", "spoked"), "thickness": ("disk", "rim"),
    "rim_width": ("rim", "spoked"), "rim_thickness": ("spoked",), "hub_radius": ("spoked",),
    "hub_thickness": ("spoked",), "bore_radius": ("spoked",), "spokes": ("spoked",),
    "spoke_width": ("spoked",), "spoke_thickness": ("spoked",), "sections": ("disk", "rim", "spoked"),
    "mesh": ("mesh",), "axis": ("mesh",), "scale": ("mesh",),
}


def register(subparsers) -> None:
    p = subparsers.add_parser("design", help="a wheel from its geometry: inertia, model, config, picture",
                              description=__doc__.splitlines()[0])
    p.add_argument("--shape", choices=("disk", "rim", "spoked", "mesh"),
                   help="the wheel (leave out to design only the drum)")
    p.add_argument("--mass", type=float, metavar="KG", help="wheel mass, kg")
    p.add_argument("--density", type=float, metavar="KG/M3", help="material density, kg/m^3 (instead of --mass)")
    for name in GEOMETRY:
        if name in ("mesh", "axis", "spokes", "sections"):
            continue
        p.add_argument("--" + name.replace("_", "-"), dest=name, type=float, metavar="M",
                       help=f"{name.replace('_', ' ')}, m ({', '.join(GEOMETRY[name])})"
                       if name != "scale" else "mesh units to m, e.g. 0.001 for mm (mesh)")
    p.add_argument("--spokes", type=int, metavar="N", help="number of spokes (spoked; default 6)")
    p.add_argument("--sections", type=int, metavar="N", help="polygon sides per circle (default 128)")
    p.add_argument("--mesh", metavar="FILE", help="STL/OBJ file (shape mesh)")
    p.add_argument("--axis", choices=("x", "y", "z"), help="the mesh's axle axis (default z)")
    p.add_argument("--pulley-mass", type=float, default=0.0, metavar="KG",
                   help="mass of the pulley drum, a solid cylinder of the pulley radius (default 0)")
    p.add_argument("--target-inertia", type=float, metavar="KG_M2",
                   help="solve for the missing mass or dimension to get this inertia (kg m^2)")
    p.add_argument("--solve", metavar="NAME", help="what to solve for with --target-inertia "
                   "(default: mass if no --mass/--density is given, else radius)")
    drum = p.add_argument_group("the drum the strap winds on (flywheel_mj.design.drum)")
    drum.add_argument("--shaft-diameter", type=float, metavar="M",
                      help="diameter of the shaft the strap is anchored on, m (pulley_radius = half)")
    drum.add_argument("--strap-thickness", type=float, metavar="M",
                      help="thickness of a strap that winds on itself, m (each turn adds it to the radius)")
    drum.add_argument("--strap-length", type=float, metavar="M",
                      help="strap length wound on the drum, m (default: the config's strap_length)")
    drum.add_argument("--cone-radii", type=float, nargs=2, metavar=("R0", "RW"),
                      help="a conical drum: the radius at the strap's anchor and where the fully "
                      "wound strap leaves it, m")
    p.add_argument("--config", metavar="FILE.toml", help="base config for the other device values")
    p.add_argument("--out", metavar="DIR", default="out/design", help="output folder (default out/design/)")
    p.set_defaults(handler=run)


def wheel_params(args: argparse.Namespace) -> dict:
    """The builder keywords given on the command line (ParameterError for misplaced ones)."""
    params = {}
    for name, shapes in GEOMETRY.items():
        value = getattr(args, name, None)
        if value is None:
            continue
        if args.shape not in shapes:
            raise ParameterError(f"--{name.replace('_', '-')} does not apply to --shape {args.shape}")
        params["path" if name == "mesh" else name] = value
    if args.shape == "mesh" and "path" not in params:
        raise ParameterError("--shape mesh needs --mesh FILE (STL or OBJ)")
    for key in ("mass", "density"):
        if getattr(args, key) is not None:
            params[key] = args.mass if key == "mass" else args.density
    return params


def make_wheel(args: argparse.Namespace, *, target: float | None = None):
    """Build the wheel the arguments describe, or solve it for the wheel's own `target` (kg m²)."""
    from .wheels import build, solve_for_target
    params = wheel_params(args)
    if target is None:
        if args.solve:
            raise ParameterError("--solve needs --target-inertia")
        if "mass" not in params and "density" not in params:
            raise ParameterError("give --mass (kg) or --density (kg/m^3), or --target-inertia to solve for the mass")
        if args.shape != "mesh" and "radius" not in params:
            raise ParameterError("give --radius (m), or --target-inertia to solve for it")
        return build(args.shape, **params), None
    solve = args.solve
    if solve is not None:
        from .wheels import check_solve
        check_solve(args.shape, solve)
    if solve is None:
        if "mass" not in params and "density" not in params:
            solve = "mass"
        elif args.shape != "mesh" and "radius" not in params:
            solve = "radius"
        else:
            raise ParameterError("--target-inertia: nothing left to solve for: leave out --mass (or "
                                 "--radius), or name it with --solve")
    elif solve in params:
        raise ParameterError(f"--solve {solve} conflicts with --{solve.replace('_', '-')} "
                             f"{params[solve]:g} (leave that out)")
    if solve != "mass" and "mass" not in params and "density" not in params:
        raise ParameterError(f"--solve {solve} needs --mass or --density")
    if solve != "radius" and args.shape != "mesh" and "radius" not in params:
        raise ParameterError("give --radius (m)")
    if solve == "mass":
        params.pop("density", None)
    return solve_for_target(args.shape, target, solve, **params), solve


def summary(wheel, device, model_inertia: float, *, pulley_mass: float, target=None, solve=None) -> dict:
    """design.json: the design, its inertia three ways, the device inertia."""
    from .mjcf import pulley_inertia
    I = wheel.inertia
    out = {
        "shape": wheel.shape, "dimensions": wheel.dims, "mass_kg": wheel.mass,
        "volume_m3": wheel.volume, "density_kg_m3": wheel.density,
        "inertia_trimesh_kg_m2": I,
        "closed_form": {"formula": wheel.closed_form_name, "inertia_kg_m2": wheel.closed_form,
                        "mesh_over_closed_minus_1": I / wheel.closed_form - 1.0,
                        "polygon_factor_minus_1": wheel.polygon_factor - 1.0},
        "mujoco": {"inertia_kg_m2": model_inertia, "relative_difference": model_inertia / (
            I + pulley_inertia(device, pulley_mass)) - 1.0, "mesh_inertia": "exact",
            "read_from": "mj_fullM at the hinge dof"},
        "pulley": {"mass_kg": pulley_mass, "inertia_kg_m2": pulley_inertia(device, pulley_mass)},
        "device_inertia_kg_m2": device.inertia,
    }
    if wheel.shape == "rim":
        r, w = wheel.dims["radius"] - 0.5 * wheel.dims["rim_width"], wheel.dims["rim_width"]
        out["thin_hoop"] = {"formula": "M R^2, R the mean radius", "inertia_kg_m2": wheel.mass * r * r,
                            "expected_excess": (w / (2 * r)) ** 2}
    if target is not None:
        out["target"] = {"inertia_kg_m2": target, "solved_for": solve,
                         "relative_error": device.inertia / target - 1.0}
    return out


def run(args: argparse.Namespace) -> int:
    from ..config import RunConfig, load_config, to_toml
    from ..outputs import staged_outputs, write_json
    from . import mjcf
    from .wheels import units_hint
    from . import drum
    base = load_config(args.config) if args.config else RunConfig()
    with_drum = drum.given(args)
    if with_drum:
        base = drum.with_drum(base, drum.drum_keys(args, base.device))
    if args.shape is None:
        if not with_drum:
            raise ParameterError("give --shape (the wheel) or the drum: --shaft-diameter with "
                                 "--strap-thickness, or --cone-radii R0 RW (with --strap-length)")
        return run_drum(args, base)
    pulley_mass = mjcf.check_mass(args.pulley_mass)
    target = args.target_inertia
    wheel_target = None
    if target is not None:                  # the wheel makes up what the pulley does not
        wheel_target = target - mjcf.pulley_inertia(base.device, pulley_mass)
        if not wheel_target > 0:
            raise ParameterError(f"target_inertia must exceed the pulley drum's "
                                 f"{target - wheel_target:g} kg m^2 (got {target:g})")
    wheel, solve = make_wheel(args, target=wheel_target)
    hint = units_hint(wheel)
    try:
        device = mjcf.designed_device(wheel, base.device, pulley_mass=pulley_mass)
    except ParameterError as err:
        raise ParameterError(f"{err}; {hint}" if hint else str(err)) from None
    if hint:
        warn(hint)
    spec = mjcf.wheel_spec(wheel, base.device, pulley_mass=pulley_mass)
    model_inertia = mjcf.axle_inertia(mjcf.compile_wheel(spec))
    info = summary(wheel, device, model_inertia, pulley_mass=pulley_mass, target=target, solve=solve)
    if with_drum:
        info["drum"] = drum.drum_summary(device)
    config = RunConfig(device=device, workout=base.workout, sim=base.sim)
    out = Path(args.out)
    with staged_outputs(out) as stage:
        mjcf.write_model(spec, wheel, stage)
        (stage / "config.toml").write_text(to_toml(config))
        save_wheel_picture(wheel, stage / "wheel.png", inertia=device.inertia)
        write_json(stage / "design.json", info)
    print(table(info))
    if with_drum:
        print(drum.drum_table(info["drum"]))
    print(f"wrote {out}/wheel.stl, wheel.xml, config.toml, wheel.png, design.json")
    return 0


def run_drum(args: argparse.Namespace, base) -> int:
    """The drum alone: its table, config.toml (the base config with the drum) and design.json."""
    from ..config import to_toml
    from ..outputs import staged_outputs, write_json
    from . import drum
    for name in ("mass", "density", "target_inertia", "solve", "mesh"):
        if getattr(args, name, None) is not None:
            raise ParameterError(f"--{name.replace('_', '-')} designs a wheel: give --shape too")
    info = {"drum": drum.drum_summary(base.device)}
    out = Path(args.out)
    with staged_outputs(out) as stage:
        (stage / "config.toml").write_text(to_toml(base))
        write_json(stage / "design.json", info)
    print(drum.drum_table(info["drum"]))
    print(f"wrote {out}/config.toml, design.json")
    return 0


def table(info: dict) -> str:
    """The printed summary."""
    dims = ", ".join(f"{k} {v:g}" if isinstance(v, (int, float)) else f"{k} {v}"
                     for k, v in info["dimensions"].items())
    cf, mj = info["closed_form"], info["mujoco"]
    rows = [f"wheel: {info['shape']} ({dims})",
            f"  mass              {info['mass_kg']:.6g} kg   volume {info['volume_m3']:.6g} m^3   "
            f"density {info['density_kg_m3']:.6g} kg/m^3",
            f"  inertia (trimesh) {info['inertia_trimesh_kg_m2']:.8g} kg m^2 about the axle",
            f"  closed form       {cf['inertia_kg_m2']:.8g} kg m^2 ({cf['formula']}): mesh/closed - 1 = "
            f"{cf['mesh_over_closed_minus_1']:+.3e}" + ("" if math.isnan(cf["polygon_factor_minus_1"]) else
                                                        f" (polygon factor {cf['polygon_factor_minus_1']:+.3e})")]
    if "thin_hoop" in info:
        h = info["thin_hoop"]
        rows.append(f"  thin hoop M R^2   {h['inertia_kg_m2']:.8g} kg m^2 (annulus exceeds it by "
                    f"(w/2R)^2 = {h['expected_excess']:.3e})")
    rows += [f"  MuJoCo (mj_fullM) {mj['inertia_kg_m2']:.8g} kg m^2 (relative difference {mj['relative_difference']:+.1e})",
             f"  pulley drum       {info['pulley']['mass_kg']:g} kg -> {info['pulley']['inertia_kg_m2']:.6g} kg m^2",
             f"  device inertia    {info['device_inertia_kg_m2']:.8g} kg m^2 (config.toml)"]
    if "target" in info:
        t = info["target"]
        rows.append(f"  target            {t['inertia_kg_m2']:g} kg m^2 by {t['solved_for']}: "
                    f"relative error {t['relative_error']:+.1e}")
    return "\n".join(rows)


def save_wheel_picture(wheel, path: str | Path, *, inertia: float) -> Path:
    """wheel.png: a 3-D view of the mesh and its face-on outline (matplotlib, no GL needed)."""
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.collections import PolyCollection
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    mesh = wheel.mesh
    tri = mesh.vertices[mesh.faces]
    light = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    shade = 0.35 + 0.6 * np.clip(mesh.face_normals @ light, 0.0, 1.0)
    colors = np.column_stack([0.25 * shade, 0.35 * shade, 0.55 * shade + 0.1, np.ones_like(shade)])
    fig = plt.figure(figsize=(10, 4.8), constrained_layout=True)
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.add_collection3d(Poly3DCollection(tri, facecolors=colors, edgecolors=colors, linewidths=0.2))
    r = float(np.max(np.abs(mesh.vertices[:, :2])))
    ax.set(xlim=(-r, r), ylim=(-r, r), zlim=(-r, r), xlabel="x (m)", ylabel="y (m)", zlabel="z: axle (m)")
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=35, azim=-60)
    ax2 = fig.add_subplot(1, 2, 2)
    top = mesh.face_normals[:, 2] > 0.5
    ax2.add_collection(PolyCollection(tri[top][:, :, :2], facecolor="#3b5b8c", edgecolor="#3b5b8c",
                                      linewidth=0.4))
    ax2.set(xlim=(-1.05 * r, 1.05 * r), ylim=(-1.05 * r, 1.05 * r), aspect="equal",
            xlabel="x (m)", ylabel="y (m)", title="face on (along the axle)")
    ax2.grid(alpha=0.3)
    fig.suptitle(f"{wheel.shape} wheel: M = {wheel.mass:.4g} kg, I = {wheel.inertia:.6g} kg m² about "
                 f"the axle (trimesh); device I = {inertia:.6g} kg m²", fontsize=10)
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
