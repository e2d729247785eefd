"""The tool loader: validation and the true mass properties."""

from pathlib import Path

import numpy as np
from pydrake.geometry import Box, Convex
from pydrake.multibody.tree import CalcSpatialInertia, SpatialInertia
import pytest

from tbas_drake.world.tools import (
    ToolFileError,
    builtin_tool_names,
    load_tool,
    parse_tool,
)


def _tool(parts, **extra):
    data = {"name": "x", "color": [0.1, 0.2, 0.3], "thickness": 0.02,
            "mass": 0.3, "parts": parts}
    data.update(extra)
    return data


def _dense_tool(parts, density, **extra):
    data = _tool(parts, **extra)
    del data["mass"]
    return data | {"density": density}


RECTANGLE = [[0.0, -0.01], [0.3, -0.01], [0.3, 0.01], [0.0, 0.01]]


def test_five_builtin_tools_load():
    assert builtin_tool_names() == ["F", "I", "T", "branch", "cloud"]
    masses = {n: load_tool(n).mass_kg for n in builtin_tool_names()}
    assert masses["cloud"] >= 1.0
    assert all(masses[n] < 0.5 for n in ("I", "T", "F", "branch"))


def test_rectangle_mass_properties_by_hand():
    # A 0.3 x 0.02 x 0.02 slab of 0.3 kg with one end at the grip point.
    props = parse_tool(_tool([RECTANGLE]), "test").mass_properties()
    assert props.mass_kg == pytest.approx(0.3)
    np.testing.assert_allclose(props.com_G, [0.15, 0.0, 0.0], atol=1e-12)
    izz = 0.3 * (0.3**2 + 0.02**2) / 12
    assert props.izz_com_kgm2 == pytest.approx(izz, rel=1e-12)
    ixx = 0.3 * (0.02**2 + 0.02**2) / 12
    assert props.inertia_about_com_G[0, 0] == pytest.approx(ixx, rel=1e-12)


def test_l_shape_mass_properties_by_hand():
    # L: a 0.2 x 0.02 bar along x and a 0.02 x 0.1 leg at its end, density
    # given; the parts do not overlap.
    bar = [[0.0, 0.0], [0.2, 0.0], [0.2, 0.02], [0.0, 0.02]]
    leg = [[0.18, 0.02], [0.2, 0.02], [0.2, 0.12], [0.18, 0.12]]
    density, t = 1000.0, 0.01
    spec = parse_tool(_dense_tool([bar, leg], density, thickness=t), "test")
    props = spec.mass_properties()
    m1, m2 = density * t * 0.2 * 0.02, density * t * 0.02 * 0.1
    c1, c2 = np.array([0.1, 0.01]), np.array([0.19, 0.07])
    com = (m1 * c1 + m2 * c2) / (m1 + m2)
    izz = (m1 * (0.2**2 + 0.02**2) / 12 + m1 * np.sum((c1 - com) ** 2)
           + m2 * (0.02**2 + 0.1**2) / 12 + m2 * np.sum((c2 - com) ** 2))
    assert props.mass_kg == pytest.approx(m1 + m2, rel=1e-12)
    np.testing.assert_allclose(props.com_G[:2], com, rtol=1e-12)
    assert props.izz_com_kgm2 == pytest.approx(izz, rel=1e-12)


def test_mass_properties_agree_with_drake_calc_spatial_inertia():
    # The hook's two parts do not overlap: Drake's inertia of each extruded
    # part, summed, is an independent oracle for the loader's union formula.
    bar = [[0.0, -0.01], [0.36, -0.01], [0.36, 0.01], [0.0, 0.01]]
    hook = [[0.34, 0.01], [0.36, 0.01], [0.36, 0.12], [0.34, 0.12]]
    tri = [[0.36, -0.01], [0.45, -0.01], [0.36, 0.05]]
    spec = parse_tool(_dense_tool([bar, hook, tri], 700.0, thickness=0.03),
                      "test")
    total = SpatialInertia.Zero()
    for part in spec.parts:
        n = len(part)
        points = np.vstack([np.c_[part, np.full(n, -0.015)],
                            np.c_[part, np.full(n, 0.015)]]).T
        total += CalcSpatialInertia(Convex(points, "part"), 700.0)
    props = spec.mass_properties()
    assert props.mass_kg == pytest.approx(total.get_mass(), rel=1e-9)
    np.testing.assert_allclose(props.com_G, total.get_com(), atol=1e-12)
    oracle = total.Shift(total.get_com()).CalcRotationalInertia()
    np.testing.assert_allclose(props.inertia_about_com_G,
                               oracle.CopyToFullMatrix3(), atol=1e-12)


def test_overlapping_parts_count_once():
    # Two copies of the same rectangle are one rectangle.
    once = parse_tool(_dense_tool([RECTANGLE], 500.0), "a")
    twice = parse_tool(_dense_tool([RECTANGLE, RECTANGLE], 500.0), "b")
    assert twice.mass_kg == pytest.approx(once.mass_kg)
    box = CalcSpatialInertia(Box(0.3, 0.02, 0.02), 500.0)
    assert once.mass_kg == pytest.approx(box.get_mass())


def test_user_tool_file_loads(hook_file: Path):
    tool = load_tool(str(hook_file))
    assert tool.name == "hook"
    assert tool.mass_kg == pytest.approx(0.25)


BAD_CASES = {
    "not convex": _tool([[[0, -0.01], [0.3, -0.01], [0.15, 0.0],
                          [0.3, 0.01], [0, 0.01]]]),
    "self-intersecting": _tool([[[0, -0.01], [0.3, 0.01], [0.3, -0.01],
                                 [0, 0.01]]]),
    "clockwise": _tool([RECTANGLE[::-1]]),
    "one connected shape": _tool([RECTANGLE, [[0.5, 0], [0.6, 0],
                                              [0.6, 0.1], [0.5, 0.1]]]),
    "grip point": _tool([[[0.1, -0.01], [0.3, -0.01], [0.3, 0.01],
                          [0.1, 0.01]]]),
    "mass must be positive": _tool([RECTANGLE], mass=-1.0),
    "thickness must be positive": _tool([RECTANGLE], thickness=0.0),
    "exactly one of": _tool([RECTANGLE], density=100.0),
    "unknown key": _tool([RECTANGLE], colour=[1, 1, 1]),
    "color": _tool([RECTANGLE], color=[2.0, 0.0, 0.0]),
    "at least 3": _tool([[[0, 0], [0.1, 0]]]),
    "no area": _tool([[[0, 0], [0.1, 0], [0.3, 0]]]),
    "repeated vertices": _tool([RECTANGLE + [RECTANGLE[0]]]),
    "thickness must be at most": _tool([RECTANGLE], thickness=0.08),
    "too small to see": _tool([[[0, -0.002], [0.01, -0.002], [0.01, 0.002],
                                [0, 0.002]]]),
    "from the grip point; at most": _tool([[[0, -0.01], [1.5, -0.01],
                                            [1.5, 0.01], [0, 0.01]]]),
    "one line of printable": _tool([RECTANGLE], name="two\nlines"),
    "must be finite": _tool([[[0, -0.01], [float("nan"), -0.01],
                              [0.3, 0.01], [0, 0.01]]]),
    "must be a number": _tool([RECTANGLE], mass="heavy"),
    "non-empty string": _tool([RECTANGLE], name=7),
    "parts must be a non-empty list": _tool([]),
}


@pytest.mark.parametrize("problem", sorted(BAD_CASES))
def test_bad_tool_rejected_with_named_problem(problem):
    with pytest.raises(ToolFileError) as error:
        parse_tool(BAD_CASES[problem], "bad.yaml")
    message = str(error.value)
    assert message.startswith("bad.yaml: ")
    assert problem in message
    assert "\n" not in message


def test_density_must_be_positive():
    with pytest.raises(ToolFileError, match="density must be positive"):
        parse_tool(_dense_tool([RECTANGLE], 0.0), "bad.yaml")


def test_unknown_name_and_malformed_file(tmp_path: Path):
    with pytest.raises(ToolFileError, match="unknown tool 'spoon'"):
        load_tool("spoon")
    with pytest.raises(ToolFileError, match="no such tool file"):
        load_tool(str(tmp_path / "missing.yaml"))
    broken = tmp_path / "broken.yaml"
    broken.write_text("name: [unclosed\n")
    with pytest.raises(ToolFileError, match="malformed YAML"):
        load_tool(str(broken))
