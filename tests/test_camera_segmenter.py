"""CameraSegmenter on synthetic images drawn with OpenCV (known centres,
angles, colours) and on a frame rendered from the world."""

from dataclasses import replace

import cv2
from matplotlib.path import Path
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import ImageRgba8U
import pytest
from shapely.geometry import Polygon

from tbas_drake.core.arm_model import WORKING_PLANE_Z, ArmModel
from tbas_drake.core.camera_model import CameraModel
from tbas_drake.core.messages import BodySchema
from tbas_drake.experiments.scenario import load_scenario
from tbas_drake.perception.camera_segmenter import CameraSegmenter
from tbas_drake.perception.frame_segmentation import (
    SELF_ID_BASE,
    SELF_TOOL_ID,
    CameraSegmenterConfig,
    SegmenterState,
)
from tbas_drake.world.scene import AddTbasWorld
from tbas_drake.world.tools import load_tool

TABLE = (31, 31, 36)
Z = WORKING_PLANE_Z
# The arm folded towards -x, well away from the drawn objects.
Q_AWAY = np.array([2.6, 0.4, 0.3])


@pytest.fixture(scope="module")
def camera():
    return CameraModel.from_config(load_scenario().camera)


def blank():
    image = np.zeros((128, 128, 3), np.uint8)
    image[:] = TABLE
    return image


def draw_box(image, camera, center_W, angle, size, color):
    """A filled rectangle of `size` (m) at `center_W`, long axis at
    `angle`, drawn with sub-pixel vertices."""
    c, s = np.cos(angle), np.sin(angle)
    half = np.array(size) / 2
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half
    corners_W = corners @ np.array([[c, s], [-s, c]]) + center_W
    fill(image, camera, corners_W, color)
    return corners_W


def fill(image, camera, polygon_W, color):
    """Colours the pixels whose centres lie inside the polygon (the
    renderer's coverage rule)."""
    u, v = np.meshgrid(np.arange(128) + 0.5, np.arange(128) + 0.5)
    uv = camera.plane_to_pixel(polygon_W, Z)
    inside = Path(uv).contains_points(np.column_stack([u.ravel(), v.ravel()]))
    image[inside.reshape(128, 128)] = color


def run(dut, frames, q=Q_AWAY, dropped=None, schema=None):
    """Feeds frames (list of images) at the segmenter's period; returns the
    observations after each. `schema`: one BodySchema, or one per frame."""
    context = dut.CreateDefaultContext()
    simulator = Simulator(dut, context)
    dut.GetInputPort("arm_state").FixValue(context, np.r_[q, np.zeros(3)])
    out = []
    for k, rgb in enumerate(frames):
        frame_schema = schema[k] if isinstance(schema, list) else schema
        if frame_schema is not None:
            dut.GetInputPort("body_schema").FixValue(
                context, AbstractValue.Make(frame_schema)
            )
        image = ImageRgba8U(128, 128)
        image.mutable_data[:, :, :3] = rgb
        image.mutable_data[:, :, 3] = 255
        dut.GetInputPort("color_image").FixValue(
            context, AbstractValue.Make(image)
        )
        if dropped is not None:
            dut.GetInputPort("frame_dropped").FixValue(
                context, [1.0 if dropped[k] else 0.0]
            )
        simulator.AdvanceTo((k + 0.5) * dut.period_s)
        out.append(dut.GetOutputPort("observations").Eval(context))
    return out


def angle_error(a, b):
    return abs((a - b + np.pi / 2) % np.pi - np.pi / 2)


def test_synthetic_objects_centres_angles_colours_and_ids(camera):
    dut = CameraSegmenter(camera, period_s=0.1)
    truth = [  # centre, angle, size, colour
        (np.array([0.30, 0.30]), 0.4, (0.20, 0.05), (230, 200, 30)),
        (np.array([-0.30, 0.50]), -1.1, (0.12, 0.04), (40, 110, 240)),
    ]
    frames = []
    for shift in (np.zeros(2), np.array([0.03, -0.02])):
        image = blank()
        for center, angle, size, color in truth:
            draw_box(image, camera, center + shift, angle, size, color)
        frames.append(image)
    first, second = run(dut, frames)
    assert first.time_s == 0.0 and not first.frame_dropped
    objects = [o for o in first.objects if not o.is_self]
    assert len(objects) == 2
    by_color = {}
    for obj in objects:
        match = min(
            truth,
            key=lambda tr: np.linalg.norm(
                np.array(obj.color) - np.array(tr[3]) / 255
            ),
        )
        by_color[obj.id] = match
        center, angle, size, color = match
        np.testing.assert_allclose(obj.color, np.array(color) / 255, atol=0.02)
        assert np.linalg.norm(obj.center_W - center) < 0.004
        assert angle_error(obj.axis_angle_rad, angle) < 0.05
        assert -np.pi / 2 < obj.axis_angle_rad <= np.pi / 2
        assert obj.area_m2 == pytest.approx(size[0] * size[1], rel=0.15)
        outline_area = cv2.contourArea(obj.contour_W.astype(np.float32))
        assert outline_area == pytest.approx(size[0] * size[1], rel=0.15)
    # The next frame: same ids by colour, centres moved with the shift.
    for obj in second.objects:
        if obj.is_self:
            continue
        center = by_color[obj.id][0] + np.array([0.03, -0.02])
        assert np.linalg.norm(obj.center_W - center) < 0.004


def draw_arm(image, camera, q, color=(140, 140, 150)):
    for outline in ArmModel().link_outlines_W(q):
        fill(image, camera, outline, color)


def test_the_arm_is_self_and_the_tool_at_its_tip_is_not(camera):
    q = np.array([1.53, -1.54, -0.49])
    X_WG = ArmModel().hand_pose(q)
    image = blank()
    draw_arm(image, camera, q)
    # A 0.2 m bar held at G along the hand.
    c, s = np.cos(X_WG[2]), np.sin(X_WG[2])
    center = X_WG[:2] + 0.1 * np.array([c, s])
    draw_box(image, camera, center, X_WG[2], (0.2, 0.03), (240, 220, 30))
    dut = CameraSegmenter(camera, period_s=0.1)
    (observations,) = run(dut, [image], q=q)
    tools = [o for o in observations.objects if not o.is_self]
    selves = [o for o in observations.objects if o.is_self]
    assert len(tools) == 1, [o.color for o in tools]
    assert {o.id for o in selves} == {SELF_ID_BASE + i for i in range(3)}
    bar = tools[0]
    assert np.linalg.norm(bar.center_W - center) < 0.006
    # The bar is whole: it reaches G (within a pixel).
    tip_distance = np.min(np.linalg.norm(bar.contour_W - X_WG[:2], axis=1))
    assert tip_distance < camera.meters_per_pixel(Z)


def test_a_dropped_frame_is_flagged_and_keeps_the_tracks(camera):
    image = blank()
    draw_box(
        image, camera, np.array([0.2, 0.4]), 0.0, (0.1, 0.04), (240, 80, 80)
    )
    dut = CameraSegmenter(camera, period_s=0.1)
    first, lost, third = run(dut, [image] * 3, dropped=[False, True, False])
    assert lost.frame_dropped and lost.objects == []
    assert not third.frame_dropped
    assert [o.id for o in first.objects if not o.is_self] == [
        o.id for o in third.objects if not o.is_self
    ]


@pytest.mark.parametrize("assimilated", [False, True])
def test_once_the_tool_is_assimilated_it_looks_at_the_watch_rate(
    camera, assimilated
):
    image = blank()
    draw_box(
        image, camera, np.array([0.2, 0.4]), 0.0, (0.1, 0.04), (240, 80, 80)
    )
    dut = CameraSegmenter(camera, period_s=1 / 30, watch_period_s=0.1)
    out = run(dut, [image] * 9, schema=BodySchema(assimilated=assimilated))
    looked = sorted({round(o.time_s * 30) for o in out})
    # Every frame before, every third frame after (10 Hz of 30 Hz).
    assert looked == (list(range(9)) if not assimilated else [0, 3, 6])
    assert all(o.objects for o in out)


def test_touching_objects_of_different_colours_are_two(camera):
    # A red disc (the target) against a brown bar (a branch): one connected
    # component, two objects, each at its own centre.
    image = blank()
    draw_box(
        image, camera, np.array([0.2, 0.4]), 0.0, (0.2, 0.03), (178, 107, 51)
    )
    disc = np.array([0.2, 0.4 + 0.015 + 0.03])
    angles = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    fill(image, camera,
         disc + 0.03 * np.column_stack([np.cos(angles), np.sin(angles)]),
         (230, 25, 25))
    dut = CameraSegmenter(camera, period_s=0.1)
    (observations,) = run(dut, [image])
    objects = [o for o in observations.objects if not o.is_self]
    assert len(objects) == 2
    red = min(objects, key=lambda o: np.linalg.norm(
        np.array(o.color) - (0.9, 0.1, 0.1)))
    brown = next(o for o in objects if o is not red)
    assert np.linalg.norm(red.center_W - disc) < 0.01
    assert np.linalg.norm(brown.center_W - [0.2, 0.4]) < 0.01
    assert red.area_m2 == pytest.approx(np.pi * 0.03**2, rel=0.3)


def test_pixel_noise_does_not_create_objects(camera):
    rng = np.random.default_rng(0)
    image = blank().astype(float) + rng.normal(0, 8, (128, 128, 3))
    image = np.clip(image, 0, 255).astype(np.uint8)
    dut = CameraSegmenter(camera, period_s=0.1)
    (observations,) = run(dut, [image])
    assert [o for o in observations.objects if not o.is_self] == []


def test_a_rendered_frame_from_the_world():
    """The render's objects against the plant's ground truth (the tool's
    pose from the plant, the distractor's from its joints)."""
    scenario = load_scenario()
    tool = load_tool("I")
    builder = DiagramBuilder()
    world = AddTbasWorld(builder, scenario, tool)
    builder.ExportOutput(world.color_image, "image")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant = world.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    q = np.array([1.2, -1.0, -0.6])
    plant.SetPositions(plant_context, world.arm, q)
    image = diagram.GetOutputPort("image").Eval(context)
    rgb = np.array(image.data)[:, :, :3]

    dut = CameraSegmenter(world.camera_model, period_s=0.1)
    (observations,) = run(dut, [rgb], q=q)
    X_WT = plant.EvalBodyPoseInWorld(plant_context, world.tool_body)
    centroid_G = np.array(tool.shape_G.centroid.coords[0])
    tool_center_W = X_WT.multiply(np.r_[centroid_G, 0.0])[:2]
    tool_angle = np.arctan2(
        X_WT.rotation().matrix()[1, 0], X_WT.rotation().matrix()[0, 0]
    )
    objects = [o for o in observations.objects if not o.is_self]
    found = min(
        objects, key=lambda o: np.linalg.norm(np.array(o.color) - tool.color)
    )
    np.testing.assert_allclose(found.color, tool.color, atol=0.1)
    assert np.linalg.norm(found.center_W - tool_center_W) < 0.008
    assert angle_error(found.axis_angle_rad, tool_angle) < 0.05
    assert found.area_m2 == pytest.approx(tool.shape_G.area, rel=0.25)

    box = plant.GetPositions(plant_context, world.distractor)
    distractor = min(
        objects,
        key=lambda o: np.linalg.norm(np.array(o.color) - (0.15, 0.45, 0.95)),
    )
    assert np.linalg.norm(distractor.center_W - box[:2]) < 0.01
    assert sum(o.is_self for o in observations.objects) == 3


def test_a_still_object_is_described_as_if_seen_afresh(camera):
    # The second frame is the first again: its objects come from the last
    # frame's results, and must equal those of a segmenter that has none.
    image = blank()
    draw_box(image, camera, np.array([0.2, 0.4]), 0.3, (0.2, 0.03),
             (178, 107, 51))
    draw_box(image, camera, np.array([-0.3, 0.6]), -0.2, (0.1, 0.08),
             (40, 160, 60))
    dut = CameraSegmenter(camera, period_s=0.1)
    first = dut.segment(image, Q_AWAY, SegmenterState(), 0.0)
    assert first.results
    remembered = dut.segment(image, Q_AWAY, first, 0.1)
    afresh = dut.segment(image, Q_AWAY, replace(first, results={}), 0.1)
    assert len(remembered.observations.objects) == len(
        afresh.observations.objects) >= 2
    for a, b, last in zip(remembered.observations.objects,
                          afresh.observations.objects,
                          first.observations.objects):
        assert (a.id, a.color, a.axis_angle_rad, a.area_m2, a.is_self) == (
            b.id, b.color, b.axis_angle_rad, b.area_m2, b.is_self)
        np.testing.assert_array_equal(a.center_W, b.center_W)
        np.testing.assert_array_equal(a.contour_W, b.contour_W)
        # (No array shared with the last frame's object.)
        assert a.center_W is not last.center_W
    np.testing.assert_array_equal(remembered.track_colors,
                                  afresh.track_colors)


# A T coloured like the target (0.9, 0.1, 0.1): its parts in G.
RED = (230, 25, 25)
T_PARTS_G = [
    np.array([[0.0, -0.012], [0.28, -0.012], [0.28, 0.012], [0.0, 0.012]]),
    np.array([[0.26, -0.10], [0.29, -0.10], [0.29, 0.10], [0.26, 0.10]]),
]


def _in_W(points_G, X_WG):
    c, s = np.cos(X_WG[2]), np.sin(X_WG[2])
    return points_G @ np.array([[c, s], [-s, c]]) + X_WG[:2]


def _disc(center, radius=0.03):
    angles = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    return center + radius * np.column_stack([np.cos(angles), np.sin(angles)])


@pytest.mark.parametrize("assimilated", [False, True])
def test_the_assimilated_tool_is_self_and_a_red_target_against_it_is_not(
    camera, assimilated
):
    # The arm holds a red T; a red disc (the target) touches its cross
    # piece from outside. Frame 1: the tool alone, on track 0 (as the body
    # schema's tool_id names it). Frame 2: the target too.
    q = np.array([1.53, -1.54, -0.49])
    X_WG = ArmModel().hand_pose(q)
    tool = Polygon(T_PARTS_G[0]).union(Polygon(T_PARTS_G[1]))
    outline_G = np.asarray(tool.exterior.coords)[:-1]
    disc_center = _in_W(np.array([[0.29 + 0.03, 0.04]]), X_WG)[0]
    frames = []
    for with_target in (False, True):
        image = blank()
        draw_arm(image, camera, q)
        for part in T_PARTS_G:
            fill(image, camera, _in_W(part, X_WG), RED)
        if with_target:
            fill(image, camera, _disc(disc_center), RED)
        frames.append(image)
    schema = BodySchema(tool_polygon_G=outline_G, tool_id=0,
                        assimilated=assimilated)
    dut = CameraSegmenter(camera, period_s=0.1)
    first, second = run(dut, frames, q=q, schema=[BodySchema(), schema])
    assert [o.id for o in first.objects if not o.is_self] == [0]
    others = [o for o in second.objects if not o.is_self]
    assert len(others) == 1
    target = others[0]
    tool_area = tool.area
    if not assimilated:
        # By colour alone the tool and the target are one object, on the
        # tool's track: the failure the body schema's tool removes.
        assert target.id == 0
        assert target.area_m2 == pytest.approx(
            tool_area + np.pi * 0.03**2, rel=0.2)
        return
    # The target is its own object on a new track, at its own centre (the
    # tool's band takes at most a pixel's strip of its near side).
    assert target.id not in (0, SELF_TOOL_ID)
    assert np.linalg.norm(target.center_W - disc_center) < 0.006
    assert target.area_m2 == pytest.approx(np.pi * 0.03**2, rel=0.3)
    # The tool is self: one is_self object where the T is.
    (seen_tool,) = [o for o in second.objects if o.id == SELF_TOOL_ID]
    assert seen_tool.is_self
    tool_center_W = _in_W(np.array(tool.centroid.coords), X_WG)[0]
    assert np.linalg.norm(seen_tool.center_W - tool_center_W) < 0.01
    assert seen_tool.area_m2 == pytest.approx(tool_area, rel=0.3)


def test_the_config_loads_from_yaml_names_bad_fields_and_is_used(camera):
    default = yaml_load_typed(schema=CameraSegmenterConfig, data="{}")
    assert default == CameraSegmenterConfig() and default.problems() == []
    bad = yaml_load_typed(schema=CameraSegmenterConfig,
                          data="{min_area_px: 0, split_angle_deg: 20.0}")
    assert bad.split_angle_deg == 20.0
    assert bad.problems() == ["min_area_px: must be at least 1, got 0"]
    with pytest.raises(ValueError, match="min_area_px"):
        CameraSegmenter(camera, period_s=0.1, config=bad)
    # A minimum area above the box's (about 40 pixels) leaves no object.
    image = blank()
    draw_box(image, camera, np.array([0.2, 0.4]), 0.0, (0.1, 0.04),
             (240, 80, 80))
    dut = CameraSegmenter(camera, period_s=0.1,
                          config=CameraSegmenterConfig(min_area_px=1000))
    (observations,) = run(dut, [image])
    assert [o for o in observations.objects if not o.is_self] == []
