"""Tool files: loading, validation, true mass properties, and the plant body.

Frame G is the grip frame: origin at the grip point, x along the hand's
pointing direction, z up (the extrusion axis). A tool is a flat shape of
uniform density, the union of convex polygons in G, extruded symmetrically
about G's xy plane.

The mass properties computed here are ground truth: the plant uses them and
the EpisodeMonitor scores against them. No TBAS module may import them.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.geometry import AddContactMaterial, Convex, ProximityProperties
from pydrake.math import RigidTransform
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import (
    RotationalInertia,
    SpatialInertia,
)
import shapely
from shapely.geometry import Point, Polygon
import yaml

from tbas_drake.core.arm_model import WORKING_PLANE_Z
from tbas_drake.core.paths import MODELS_DIR
from tbas_drake.core.yaml_files import READ_ERRORS, read_problem

TOOLS_DIR = MODELS_DIR / "tools"

# Vertices closer than this are one vertex; a grip-point gap below it counts
# as touching.
_GEOMETRY_TOLERANCE_M = 1e-6
# The tool is extruded about the working plane, 0.03 m above the table: a
# thicker tool would drag on the table. A tool must be big enough for the
# camera to see (a 128 px image covers ~1.6 m) and small enough to swing.
MAX_THICKNESS_M = 0.05
MIN_AREA_M2 = 1e-4
MAX_REACH_M = 1.0
# A part whose vertices stray off its first edge's line by less than this
# fraction of the edge's length times the part's extent has no area.
_COLLINEAR_FRACTION = 1e-9
# A turn this slightly clockwise between edges is rounding, not a dent.
_CONVEX_TOLERANCE = 1e-12


class ToolFileError(ValueError):
    """A tool file that cannot describe a physical tool."""


@dataclass(frozen=True)
class MassProperties:
    """Mass, centre of mass p_GoGcm_G and rotational inertia about Gcm in G."""

    mass_kg: float
    com_G: np.ndarray  # (3,)
    inertia_about_com_G: np.ndarray  # (3, 3)

    @property
    def izz_com_kgm2(self) -> float:
        return float(self.inertia_about_com_G[2, 2])

    def to_spatial_inertia(self) -> SpatialInertia:
        """The spatial inertia about Go, expressed in G."""
        J = self.inertia_about_com_G
        rotational = RotationalInertia(
            J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2]
        )
        return SpatialInertia.MakeFromCentralInertia(
            self.mass_kg, self.com_G, rotational
        )


@dataclass(frozen=True)
class ToolSpec:
    """A validated tool file."""

    name: str
    color: tuple[float, float, float]
    thickness_m: float
    parts: tuple[np.ndarray, ...]  # each (n, 2), counter-clockwise, convex
    mass_kg: float
    source: str

    @property
    def shape_G(self) -> Polygon:
        """The tool's outline in G: the union of its parts."""
        return shapely.union_all([Polygon(p) for p in self.parts])

    @property
    def density_kg_m3(self) -> float:
        return self.mass_kg / (self.shape_G.area * self.thickness_m)

    def mass_properties(self) -> MassProperties:
        return compute_mass_properties(
            self.shape_G, self.thickness_m, self.density_kg_m3
        )


def _area_moments(ring: np.ndarray) -> tuple[float, float, float, float,
                                             float, float]:
    """Signed ∫1, ∫x, ∫y, ∫x², ∫y², ∫xy over a closed ring (CCW positive)."""
    x0, y0 = ring[:-1, 0], ring[:-1, 1]
    x1, y1 = ring[1:, 0], ring[1:, 1]
    cross = x0 * y1 - x1 * y0
    a = cross.sum() / 2
    sx = ((x0 + x1) * cross).sum() / 6
    sy = ((y0 + y1) * cross).sum() / 6
    sxx = ((x0**2 + x0 * x1 + x1**2) * cross).sum() / 12
    syy = ((y0**2 + y0 * y1 + y1**2) * cross).sum() / 12
    sxy = ((x0 * y1 + 2 * x0 * y0 + 2 * x1 * y1 + x1 * y0) * cross).sum() / 24
    return a, sx, sy, sxx, syy, sxy


def compute_mass_properties(
    shape_G: Polygon, thickness_m: float, density_kg_m3: float
) -> MassProperties:
    """Exact mass properties of a uniform slab with outline `shape_G`,
    extruded symmetrically about z = 0."""
    shape_G = shapely.geometry.polygon.orient(shape_G, sign=1.0)
    rings = [np.asarray(shape_G.exterior.coords)]
    rings += [np.asarray(r.coords) for r in shape_G.interiors]
    totals = np.sum([_area_moments(r) for r in rings], axis=0)
    area, sx, sy, sxx, syy, sxy = totals
    mass = density_kg_m3 * thickness_m * area
    cx, cy = sx / area, sy / area
    per_area = density_kg_m3 * thickness_m
    # Area second moments about the centroid.
    jxx = syy - area * cy**2  # ∫(y - cy)²
    jyy = sxx - area * cx**2  # ∫(x - cx)²
    jxy = sxy - area * cx * cy
    slab = mass * thickness_m**2 / 12
    inertia = np.array(
        [
            [per_area * jxx + slab, -per_area * jxy, 0.0],
            [-per_area * jxy, per_area * jyy + slab, 0.0],
            [0.0, 0.0, per_area * (jxx + jyy)],
        ]
    )
    return MassProperties(mass, np.array([cx, cy, 0.0]), inertia)


def _fail(source: str, message: str):
    raise ToolFileError(f"{source}: {message}")


def _as_float(value, what: str, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(source, f"{what} must be a number, got {value!r}")
    if not np.isfinite(value):
        _fail(source, f"{what} must be finite, got {value!r}")
    return float(value)


def _validate_part(raw, index: int, source: str) -> np.ndarray:
    where = f"part {index}"
    if not isinstance(raw, list) or len(raw) < 3:
        _fail(source, f"{where} must be a list of at least 3 [x, y] vertices")
    points = []
    for k, vertex in enumerate(raw):
        if not isinstance(vertex, list) or len(vertex) != 2:
            _fail(source, f"{where} vertex {k} must be [x, y], got {vertex!r}")
        points.append([_as_float(c, f"{where} vertex {k}", source)
                       for c in vertex])
    points = np.array(points)
    edges = np.roll(points, -1, axis=0) - points
    if np.any(np.linalg.norm(edges, axis=1) < _GEOMETRY_TOLERANCE_M):
        _fail(source, f"{where} has repeated vertices")
    first_edge = points[1] - points[0]
    offsets = points - points[0]
    spread = offsets[:, 0] * first_edge[1] - offsets[:, 1] * first_edge[0]
    if np.abs(spread).max() <= _COLLINEAR_FRACTION * np.linalg.norm(
            first_edge) * np.ptp(points, axis=0).max():
        _fail(source, f"{where} has no area (its vertices are collinear)")
    polygon = Polygon(points)
    if not polygon.is_valid:
        _fail(source, f"{where} is self-intersecting")
    signed_area = _area_moments(np.vstack([points, points[:1]]))[0]
    if signed_area <= 0:
        _fail(source, f"{where} is clockwise; list vertices counter-clockwise")
    following = np.roll(edges, -1, axis=0)
    turns = edges[:, 0] * following[:, 1] - edges[:, 1] * following[:, 0]
    if np.any(turns < -_CONVEX_TOLERANCE):
        _fail(source, f"{where} is not convex")
    return points


_ALLOWED_KEYS = {"name", "color", "thickness", "mass", "density", "parts"}


def parse_tool(data, source: str) -> ToolSpec:
    """Validate the parsed YAML of a tool file; raise ToolFileError."""
    if not isinstance(data, dict):
        _fail(source, "a tool file must be a YAML mapping")
    unknown = set(data) - _ALLOWED_KEYS
    if unknown:
        _fail(source, f"unknown key(s) {sorted(unknown)}")
    for key in ("name", "color", "thickness", "parts"):
        if key not in data:
            _fail(source, f"missing key '{key}'")
    name = data["name"]
    if not isinstance(name, str) or not name.strip():
        _fail(source, "name must be a non-empty string")
    if not name.isprintable():
        _fail(source, "name must be one line of printable characters")
    color = data["color"]
    if (not isinstance(color, list) or len(color) != 3
            or not all(0 <= _as_float(c, "color", source) <= 1
                       for c in color)):
        _fail(source, "color must be [r, g, b] with each in [0, 1]")
    thickness = _as_float(data["thickness"], "thickness", source)
    if thickness <= 0:
        _fail(source, f"thickness must be positive, got {thickness}")
    if thickness > MAX_THICKNESS_M:
        _fail(source, f"thickness must be at most {MAX_THICKNESS_M} m (the "
              f"tool is centred {WORKING_PLANE_Z} m above the table), got "
              f"{thickness}")
    if ("mass" in data) == ("density" in data):
        _fail(source, "give exactly one of 'mass' and 'density'")
    if not isinstance(data["parts"], list) or not data["parts"]:
        _fail(source, "parts must be a non-empty list of polygons")
    parts = tuple(_validate_part(p, i, source)
                  for i, p in enumerate(data["parts"]))
    shape = shapely.union_all([Polygon(p) for p in parts])
    if shape.geom_type != "Polygon":
        _fail(source, "parts do not form one connected shape")
    if shape.distance(Point(0.0, 0.0)) > _GEOMETRY_TOLERANCE_M:
        _fail(source, "the shape does not reach the grip point (0, 0)")
    if shape.area < MIN_AREA_M2:
        _fail(source, f"the shape's area {shape.area:.2e} m^2 is below "
              f"{MIN_AREA_M2:.0e} m^2 (too small to see)")
    reach = shapely.hausdorff_distance(Point(0.0, 0.0), shape)
    if reach > MAX_REACH_M:
        _fail(source, f"the shape reaches {reach:.2f} m from the grip "
              f"point; at most {MAX_REACH_M} m")
    if "mass" in data:
        mass = _as_float(data["mass"], "mass", source)
        if mass <= 0:
            _fail(source, f"mass must be positive, got {mass}")
    else:
        density = _as_float(data["density"], "density", source)
        if density <= 0:
            _fail(source, f"density must be positive, got {density}")
        mass = density * shape.area * thickness
    return ToolSpec(
        name=name.strip(),
        color=tuple(float(c) for c in color),
        thickness_m=thickness,
        parts=parts,
        mass_kg=mass,
        source=source,
    )


def resolve_tool_path(name_or_file: str) -> Path:
    """A tool name from models/tools/, or a path to a tool file."""
    path = Path(name_or_file)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.is_file():
            raise ToolFileError(f"{name_or_file}: no such tool file")
        return path
    candidate = TOOLS_DIR / f"{name_or_file}.yaml"
    if not candidate.is_file():
        known = ", ".join(builtin_tool_names())
        raise ToolFileError(
            f"unknown tool '{name_or_file}' (known: {known}; or give a file)")
    return candidate


def builtin_tool_names() -> list[str]:
    return sorted(p.stem for p in TOOLS_DIR.glob("*.yaml"))


def load_tool(name_or_file: str) -> ToolSpec:
    """Load and validate a tool by name or file; raise ToolFileError.
    Whether the arm can carry it is experiments.payload's question
    (load_carryable_tool)."""
    path = resolve_tool_path(name_or_file)
    try:
        data = yaml.safe_load(path.read_text())
    except READ_ERRORS as e:
        raise ToolFileError(read_problem(path, e)) from None
    return parse_tool(data, str(path))


def AddToolBody(plant: MultibodyPlant, tool: ToolSpec, *,
                instance_name: str, body_name: str,
                friction: CoulombFriction):
    """Adds the tool as one rigid body whose frame is the tool file's G,
    with its true mass properties and one convex collision and visual
    geometry per part (geometry names start with `body_name`), in a model
    instance of its own. Returns the body."""
    properties = tool.mass_properties()
    instance = plant.AddModelInstance(instance_name)
    body = plant.AddRigidBody(body_name, instance,
                              properties.to_spatial_inertia())
    half = tool.thickness_m / 2
    rgba = np.array([*tool.color, 1.0])
    for i, part in enumerate(tool.parts):
        n = len(part)
        points = np.vstack([
            np.hstack([part, np.full((n, 1), -half)]),
            np.hstack([part, np.full((n, 1), half)]),
        ]).T
        shape = Convex(points, f"{tool.name}_part{i}")
        proximity = ProximityProperties()
        AddContactMaterial(friction=friction, properties=proximity)
        plant.RegisterCollisionGeometry(
            body, RigidTransform(), shape, f"{body_name}_part{i}", proximity)
        plant.RegisterVisualGeometry(
            body, RigidTransform(), shape, f"{body_name}_part{i}_visual",
            rgba)
    return body


def AddTool(plant: MultibodyPlant, tool: ToolSpec, *, parent_frame,
            friction: CoulombFriction):
    """Adds the tool (AddToolBody) welded at its G to `parent_frame` (the
    arm's grip frame). Returns the body and its weld joint."""
    body = AddToolBody(plant, tool, instance_name="tool", body_name="tool",
                       friction=friction)
    weld = plant.WeldFrames(parent_frame, body.body_frame(), RigidTransform())
    return body, weld
