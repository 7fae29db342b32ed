"""Put a designed wheel into the device's MuJoCo model as a mesh with exact inertia.

What the compiled model's inertia about the axle contains (kg m²):

- the wheel mesh, from MuJoCo's own integration of the mesh (``<mesh inertia="exact">``;
  the default ``legacy`` mode would fill the spokes' windows and the rim's hole); the
  geom carries the wheel's mass, so its density is mass/volume as in trimesh;
- the pulley drum, as a solid cylinder of mass `pulley_mass` (default 0: massless) and
  the device's pulley radius r: ½·m·r² about the axle;
- nothing else: the hub, axle and marker geoms stay visual (no mass).

How: in MuJoCo 4.0.1 a body parsed with an ``<inertial>`` keeps it even after
``explicitinertial = False`` (measured), so the mesh geom goes into a child body
``wheel_geometry`` welded to ``wheel`` (no joint), whose inertia MuJoCo computes from
the mesh, and the explicit inertial of ``wheel`` becomes that of the pulley drum
(zero when massless). The hinge sees the sum. The geom keeps the name ``wheel_disk``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import cast

import numpy as np

from ..model import HINGE, build_spec
from ..params import Device, ParameterError, check_number
from .wheels import Wheel

GEOMETRY_BODY = "wheel_geometry"
WHEEL_GEOM = "wheel_disk"
MESH_NAME = "wheel_mesh"
ASSET = "wheel.stl"
PULLEY = "pulley_drum"

#: Rotation taking the mesh's axle (+z) onto the hinge axis (+y): −90° about x.
MESH_QUAT = (math.sqrt(0.5), -math.sqrt(0.5), 0.0, 0.0)


def pulley_inertia(device: Device, pulley_mass: float) -> float:
    """½·m·r² of a solid drum of mass `pulley_mass` (kg) and the device's pulley radius (kg m²)."""
    return 0.5 * pulley_mass * device.pulley_radius**2


def check_mass(pulley_mass) -> float:
    """The pulley drum's mass, kg: a finite number ≥ 0."""
    return check_number("pulley_mass", pulley_mass, 0.0, math.inf, unit="kg")


def designed_device(wheel: Wheel, device: Device = Device(), *, pulley_mass: float = 0.0) -> Device:
    """`device` with inertia = wheel (trimesh) + pulley drum, the number `simulate` uses."""
    return device.replace(inertia=wheel.inertia + pulley_inertia(device, check_mass(pulley_mass)))


def wheel_spec(wheel: Wheel, device: Device = Device(), *, pulley_mass: float = 0.0,
               asset: str = ASSET):
    """`build_spec(device)` with `wheel`'s mesh as the wheel's geom (inertia="exact").

    The mesh is held in the spec's assets as binary STL under the name `asset` (write
    it beside the XML with `write_model`). `device.inertia` is replaced by what the
    geometry gives (see the module docstring). Returns an `MjSpec`.
    """
    import mujoco
    m_p = check_mass(pulley_mass)
    spec = build_spec(designed_device(wheel, device, pulley_mass=m_p))
    wheel_body = spec.body("wheel")
    drum = spec.geom(PULLEY)
    r, half = float(drum.size[0]), float(drum.size[1])
    wheel_body.mass = m_p
    wheel_body.ipos = list(drum.pos)
    wheel_body.iquat = [1.0, 0.0, 0.0, 0.0]
    transverse = m_p * (3 * r * r + 4 * half * half) / 12.0
    wheel_body.inertia = [transverse, 0.5 * m_p * r * r, transverse]

    spec.delete(spec.geom(WHEEL_GEOM))
    mesh = spec.add_mesh(name=MESH_NAME, file=asset)
    mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_EXACT
    spec.assets = {**dict(spec.assets), asset: mesh_bytes(wheel)}
    body = wheel_body.add_body(name=GEOMETRY_BODY, pos=[0.0, 0.0, 0.0])
    body.add_geom(default=spec.find_default("wheel"), name=WHEEL_GEOM,
                  type=mujoco.mjtGeom.mjGEOM_MESH, meshname=MESH_NAME, quat=list(MESH_QUAT),
                  mass=wheel.mass)
    return spec


def mesh_bytes(wheel: Wheel) -> bytes:
    """The wheel's mesh as binary STL (float32 vertices: ~1e-7 relative in the inertia)."""
    return cast(bytes, wheel.mesh.export(file_type="stl"))   # binary STL: bytes


def compile_wheel(spec):
    """Compile, turning MuJoCo's compile errors into ParameterError."""
    try:
        return spec.compile()
    except ValueError as err:
        raise ParameterError(f"the wheel model failed to compile: {str(err).splitlines()[0]}") from None


def axle_inertia(model) -> float:
    """The hinge's diagonal of the joint-space mass matrix (`mj_fullM`) at qpos = home, kg m².

    This is the rotating assembly's moment of inertia about the axle plus the hinge's
    armature (0 in this model); `body_inertia` would give principal moments instead.
    """
    import mujoco
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    dof = int(model.joint(HINGE).dofadr[0])
    return float(full[dof, dof])


def write_model(spec, wheel: Wheel, out_dir: str | Path, *, asset: str = ASSET,
                xml_name: str = "wheel.xml") -> tuple[Path, Path]:
    """Write the mesh (`asset`, STL) and the whole model (`xml_name`) into `out_dir`.

    The XML names the mesh by its file name, so it loads from that folder
    (``mujoco.MjModel.from_xml_path``). Returns (xml path, mesh path).
    """
    out = Path(out_dir)
    stl = out / asset
    stl.write_bytes(mesh_bytes(wheel))
    xml = out / xml_name
    xml.write_text(spec.to_xml())
    return xml, stl
