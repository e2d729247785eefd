"""The world: the plant (arm, tool, table, target, blinder, distractor), the
robot's sensors (encoders, wrist force/torque, tactile skin, camera) and the
distractor's own drive.

Sensor models turn plant state into what a real sensor reports; they live
here, apart from the TBAS modules, which see only their output ports.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.common.value import AbstractValue, Value
from pydrake.geometry import (
    AddContactMaterial,
    Box,
    CollisionFilterDeclaration,
    Cylinder,
    MakeRenderEngineVtk,
    ProximityProperties,
    RenderEngineVtkParams,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    ContactResults,
    CoulombFriction,
    MultibodyPlant,
)
from pydrake.multibody.tree import RigidBody, SpatialInertia
from pydrake.systems.controllers import PidController
from pydrake.systems.framework import (
    BasicVector,
    DiagramBuilder,
    InputPort,
    LeafSystem,
    OutputPort,
)
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Gain,
    LinearSystem,
    RandomSource,
    TrajectorySource,
)
from pydrake.systems.sensors import RgbdSensor
from pydrake.trajectories import PiecewisePolynomial

from tbas_drake.core.arm_model import NUM_JOINTS, WORKING_PLANE_Z
from tbas_drake.core.arm_plant import AddArm
from tbas_drake.core.camera_model import CameraModel
from tbas_drake.core.messages import TactileContacts
from tbas_drake.world.scenario import Scenario
from tbas_drake.world.tools import AddTool, ToolSpec

ARM_LINK_NAMES = ("link1", "link2", "link3")
TARGET_RADIUS_M = 0.03
# The target's centre of mass is at the working plane, where tools touch
# it: a push there cannot tip it over.
TARGET_HEIGHT_M = 0.06
TARGET_FOOT_RADIUS_M = 0.004


@dataclass
class World:
    """Handles to what AddTbasWorld added. Ground-truth handles (plant,
    bodies) are for the EpisodeMonitor and tests only."""

    plant: MultibodyPlant
    scene_graph: object
    arm: object  # ModelInstanceIndex
    tool: ToolSpec | None
    tool_body: RigidBody | None
    target_body: RigidBody | None
    distractor: object | None
    camera_model: CameraModel
    # What the robot senses and commands:
    arm_state: OutputPort  # encoders [q, v]
    arm_actuation: InputPort  # joint torques
    # [τ, f] in G, the mean of each report period, noisy and noise-free.
    wrist_wrench: OutputPort
    wrist_wrench_noise_free: OutputPort
    tactile_contacts: OutputPort
    color_image: OutputPort
    post_body: RigidBody | None = None  # scenario.post, ground truth

    def target_xy_slice(self) -> slice | None:
        """Where the target's x, y sit in the plant's positions (None
        without a target)."""
        if self.target_body is None:
            return None
        # A floating body's positions: quaternion (4), then translation (3).
        start = self.target_body.floating_positions_start() + 4
        return slice(start, start + 2)


class WristWrenchSensor(LeafSystem):
    """The wrist force/torque sensor's ideal reading: the reaction wrench of
    the weld between the hand and the tool, F_CJc_Jc (on the tool, at G,
    expressed in G), as [τx, τy, τz, fx, fy, fz]. Zero with no tool.

    .. pydrake_system::

        name: WristWrenchSensor
        input_ports:
        - reaction_forces
        output_ports:
        - wrench
    """

    def __init__(self, weld_index: int | None):
        super().__init__()
        self._weld_index = weld_index
        self._reaction_forces = self.DeclareAbstractInputPort(
            "reaction_forces", Value[list[SpatialForce]]([]))
        self.DeclareVectorOutputPort("wrench", 6, self._calc_wrench)

    def _calc_wrench(self, context, output: BasicVector):
        # The one Python step of the sensor (noise and bias are Drake
        # primitives): pick the weld's entry. Most of its cost is pydrake
        # converting the plant's std::vector<SpatialForce> into a list.
        if self._weld_index is None:
            output.SetZero()
            return
        forces = self._reaction_forces.Eval(context)
        output.SetFromVector(forces[self._weld_index].get_coeffs())


class TactileSkin(LeafSystem):
    """The tactile skin on the arm's links: the contacts the links feel, with
    point, normal force and the skin's outward normal there (from the
    plant's contact results, as a real skin reports pressure where it is
    touched and knows which way each of its patches faces).

    .. pydrake_system::

        name: TactileSkin
        input_ports:
        - contact_results
        output_ports:
        - tactile_contacts
    """

    def __init__(self, plant: MultibodyPlant, link_bodies: list[RigidBody]):
        super().__init__()
        self._link_of_body = {
            body.index(): i for i, body in enumerate(link_bodies)}
        self._contact_results = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults()))
        self.DeclareAbstractOutputPort(
            "tactile_contacts", lambda: AbstractValue.Make(TactileContacts()),
            self._calc_contacts)
        self._plant = plant

    def _calc_contacts(self, context, output):
        # This runs at every plant step: most contacts are not on the arm
        # (the target's and the distractor's feet on the table), so each
        # costs only its two body lookups.
        results = self._contact_results.Eval(context)
        touched = TactileContacts(time_s=context.get_time())
        links = self._link_of_body
        for k in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(k)
            link_a = links.get(info.bodyA_index())
            link_b = links.get(info.bodyB_index())
            if link_a is None and link_b is None:
                continue
            point = np.array(info.contact_point()[:2])
            nhat_BA = np.asarray(info.point_pair().nhat_BA_W)
            force = float(abs(np.dot(info.contact_force(), nhat_BA)))
            # nhat_BA_W points from B into A: out of B, into A.
            for link, outward in ((link_a, -nhat_BA), (link_b, nhat_BA)):
                if link is not None:
                    touched.link_indices.append(link)
                    touched.points_W.append(point.copy())
                    touched.normal_forces_N.append(force)
                    touched.normals_W.append(outward[:2].copy())
        output.set_value(touched)


def _window_mean(size: int, samples: int, time_step: float) -> LinearSystem:
    """A discrete LinearSystem whose output is the mean of the last
    `samples` values its input had at the plant's steps: its state holds
    them, shifted each step. Read before the next step (an unrestricted
    update or a publish event), the window ends with the reaction of the
    step that produced the current state: it spans the same steps as the
    encoders' change since `samples` steps ago."""
    stored = size * samples
    A = np.zeros((stored, stored))
    A[size:, :-size] = np.eye(stored - size)
    B = np.zeros((stored, size))
    B[:size] = np.eye(size)
    C = np.tile(np.eye(size), (1, samples)) / samples
    D = np.zeros((size, size))
    return LinearSystem(A, B, C, D, time_period=time_step)


def _add_wrist_sensor(builder: DiagramBuilder, plant: MultibodyPlant,
                      weld_index: int | None, scenario: Scenario):
    """The wrench sampled at every plant step with seeded white noise,
    reported as the mean of the last report period, plus a constant bias.
    Returns (the mean of the ideal samples, the sensor's report)."""
    config = scenario.wrist_sensor
    time_step = scenario.plant.time_step
    samples = config.samples_per_report(time_step)
    ideal = builder.AddNamedSystem(
        "wrist_wrench_sensor", WristWrenchSensor(weld_index))
    builder.Connect(plant.get_reaction_forces_output_port(),
                    ideal.get_input_port())
    noise = builder.AddNamedSystem("wrist_noise", RandomSource(
        RandomDistribution.kGaussian, 6, time_step))
    sigma = np.array([config.torque_sigma_Nm] * 3 + [config.force_sigma_N] * 3)
    scale = builder.AddNamedSystem("wrist_noise_sigma", Gain(sigma))
    builder.Connect(noise.get_output_port(), scale.get_input_port())
    # The ideal and the noise part are averaged apart, so that the
    # noise-free port is the same filter without the noise.
    ideal_mean = builder.AddNamedSystem(
        "wrist_mean", _window_mean(6, samples, time_step))
    noise_mean = builder.AddNamedSystem(
        "wrist_noise_mean", _window_mean(6, samples, time_step))
    builder.Connect(ideal.get_output_port(), ideal_mean.get_input_port())
    builder.Connect(scale.get_output_port(), noise_mean.get_input_port())
    ideal_port = ideal_mean.get_output_port()
    noise_port = noise_mean.get_output_port()
    bias = builder.AddNamedSystem(
        "wrist_bias", ConstantVectorSource(np.asarray(config.bias, float)))
    total = builder.AddNamedSystem("wrist_wrench", Adder(3, 6))
    builder.Connect(ideal_port, total.get_input_port(0))
    builder.Connect(noise_port, total.get_input_port(1))
    builder.Connect(bias.get_output_port(), total.get_input_port(2))
    return ideal_port, total.get_output_port()


def distractor_trajectory(scenario: Scenario,
                          hand_path=None) -> PiecewisePolynomial:
    """The distractor's (x, y, yaw) against time: its circle, or first the
    hand's own path (shifted) when the scenario asks for an in-step phase.
    `hand_path(t) -> (x, y, φ)` gives the scripted hand motion."""
    config = scenario.distractor
    duration = scenario.time_limit_s + 1.0
    times = np.arange(0.0, duration, 0.02)
    omega = 2 * np.pi / config.period_s
    center = np.asarray(config.center_W)
    samples = np.vstack([
        center[0] + config.radius_m * np.cos(omega * times),
        center[1] + config.radius_m * np.sin(omega * times),
        omega * times,
    ])
    if config.in_step_until_s > 0 and hand_path is not None:
        offset = np.asarray(config.in_step_offset_W)
        blend_s = 0.5
        for k, t in enumerate(times):
            if t > config.in_step_until_s + blend_s:
                break
            x, y, phi = hand_path(t)
            in_step = np.array([x + offset[0], y + offset[1], phi])
            w = np.clip((t - config.in_step_until_s) / blend_s, 0.0, 1.0)
            samples[:, k] = (1 - w) * in_step + w * samples[:, k]
    return PiecewisePolynomial.CubicShapePreserving(times, samples, True)


def AddTbasWorld(builder: DiagramBuilder, scenario: Scenario,
                 tool: ToolSpec | None, *, hand_path=None,
                 initial_arm_q=None) -> World:
    """Adds the plant, scene graph, sensors and distractor drive to
    `builder`. `tool=None` leaves the hand empty. The plant's default state
    has the arm at `initial_arm_q` and the distractor at its path's start."""
    plant, scene_graph = AddMultibodyPlant(scenario.plant, builder)
    parser = Parser(plant)
    arm = AddArm(plant, parser)
    parser.AddModelsFromUrl("package://tbas_drake/table.sdf")
    table = plant.GetModelInstanceByName("table")
    plant.WeldFrames(plant.world_frame(),
                     plant.GetFrameByName("table_top", table),
                     RigidTransform([0.0, 0.4, -0.025]))
    if scenario.blinder.present:
        _add_blinder(plant, scenario)

    friction = CoulombFriction(scenario.table_friction,
                               scenario.table_friction)
    link_bodies = [plant.GetBodyByName(n, arm) for n in ARM_LINK_NAMES]
    tool_body, tool_weld = None, None
    if tool is not None:
        tool_body, tool_weld = AddTool(plant, tool,
                            parent_frame=plant.GetFrameByName("grip", arm),
                            friction=friction)
    target_body = None
    if scenario.target.present:
        target_body = _add_target(plant, scenario)
    post_body = None
    if scenario.post.present:
        post_body = _add_post(plant, scenario)
    distractor = None
    if scenario.distractor.present:
        (distractor,) = parser.AddModelsFromUrl(
            "package://tbas_drake/distractor.sdf")
    plant.Finalize()

    if target_body is not None:
        x, y = scenario.target.position_W
        plant.SetDefaultFloatingBaseBodyPose(
            target_body, RigidTransform([x, y, 0.0]))

    # The arm never collides with itself or its own tool.
    arm_and_tool = link_bodies + ([tool_body] if tool_body else [])
    geometries = plant.CollectRegisteredGeometries(arm_and_tool)
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeWithin(geometries))

    weld_index = None if tool_weld is None else int(tool_weld.index())
    wrench_ideal, wrench_noisy = _add_wrist_sensor(
        builder, plant, weld_index, scenario)

    skin = builder.AddNamedSystem("tactile_skin",
                                  TactileSkin(plant, link_bodies))
    builder.Connect(plant.get_contact_results_output_port(),
                    skin.get_input_port())

    if initial_arm_q is not None:
        plant.SetDefaultPositions(arm, np.asarray(initial_arm_q, float))
    if distractor is not None:
        trajectory = distractor_trajectory(scenario, hand_path)
        plant.SetDefaultPositions(distractor, trajectory.value(0.0)[:, 0])
        source = builder.AddNamedSystem(
            "distractor_path", TrajectorySource(trajectory, 1))
        # Yaw gains sized for the box's 1e-3 kg·m² (kd·h/I < 2 at h = 1 ms;
        # 40 N·m·s/rad made the explicit yaw loop unstable).
        pid = builder.AddNamedSystem("distractor_drive", PidController(
            kp=np.array([400.0, 400.0, 10.0]), ki=np.zeros(3),
            kd=np.array([40.0, 40.0, 0.2])))
        builder.Connect(plant.get_state_output_port(distractor),
                        pid.get_input_port_estimated_state())
        builder.Connect(source.get_output_port(),
                        pid.get_input_port_desired_state())
        builder.Connect(pid.get_output_port_control(),
                        plant.get_actuation_input_port(distractor))

    camera_model, image_port = _add_camera(builder, scene_graph, scenario)
    return World(
        plant=plant, scene_graph=scene_graph, arm=arm, tool=tool,
        tool_body=tool_body, target_body=target_body, distractor=distractor,
        camera_model=camera_model,
        arm_state=plant.get_state_output_port(arm),
        arm_actuation=plant.get_actuation_input_port(arm),
        wrist_wrench=wrench_noisy, wrist_wrench_noise_free=wrench_ideal,
        tactile_contacts=skin.get_output_port(),
        color_image=image_port, post_body=post_body)


def _add_blinder(plant: MultibodyPlant, scenario: Scenario):
    """The screen: a thin grey box over the blinder region, visual only,
    so the camera cannot see below it and nothing collides with it."""
    config = scenario.blinder
    (x0, x1), (y0, y1) = config.x_range, config.y_range
    plant.RegisterVisualGeometry(
        plant.world_body(),
        RigidTransform([(x0 + x1) / 2, (y0 + y1) / 2, config.height_m]),
        Box(x1 - x0, y1 - y0, 0.005), "blinder",
        np.array([0.6, 0.6, 0.6, 1.0]))


def _add_target(plant: MultibodyPlant, scenario: Scenario) -> RigidBody:
    """The target: a cylinder (r 3 cm, h 6 cm) standing on the table, free to
    slide, red so that the camera sees it when it is not hidden."""
    config = scenario.target
    inertia = SpatialInertia.SolidCylinderWithMass(
        config.mass_kg, TARGET_RADIUS_M, TARGET_HEIGHT_M, [0.0, 0.0, 1.0])
    inertia = inertia.Shift([0.0, 0.0, -TARGET_HEIGHT_M / 2])
    instance = plant.AddModelInstance("target")
    body = plant.AddRigidBody("target", instance, inertia)
    proximity = ProximityProperties()
    AddContactMaterial(friction=CoulombFriction(
        config.friction, config.friction), properties=proximity)
    # The wall that tools touch stands just clear of the table; four small
    # feet carry the target, because point contact of a flat face on a flat
    # face is one arbitrary point and makes the target spin.
    wall_height = TARGET_HEIGHT_M - TARGET_FOOT_RADIUS_M
    plant.RegisterCollisionGeometry(
        body, RigidTransform([0.0, 0.0, TARGET_HEIGHT_M - wall_height / 2]),
        Cylinder(TARGET_RADIUS_M, wall_height), "target", proximity)
    for k in range(4):
        angle = np.pi / 4 + k * np.pi / 2
        p_BFoot = [0.7 * TARGET_RADIUS_M * np.cos(angle),
                   0.7 * TARGET_RADIUS_M * np.sin(angle),
                   TARGET_FOOT_RADIUS_M]
        plant.RegisterCollisionGeometry(
            body, RigidTransform(p_BFoot), Sphere(TARGET_FOOT_RADIUS_M),
            f"target_foot{k}", proximity)
    plant.RegisterVisualGeometry(
        body, RigidTransform([0.0, 0.0, TARGET_HEIGHT_M / 2]),
        Cylinder(TARGET_RADIUS_M, TARGET_HEIGHT_M), "target_visual",
        np.array([0.9, 0.1, 0.1, 1.0]))
    return body


def _add_post(plant: MultibodyPlant, scenario: Scenario) -> RigidBody:
    """A fixed post: a grey cylinder welded to the world, standing on the
    table, tall enough to meet the tool in the working plane."""
    config = scenario.post
    instance = plant.AddModelInstance("post")
    body = plant.AddRigidBody(
        "post", instance, SpatialInertia.SolidCylinderWithMass(
            1.0, config.radius_m, config.height_m, [0.0, 0.0, 1.0]))
    x, y = config.position_W
    plant.WeldFrames(plant.world_frame(), body.body_frame(),
                     RigidTransform([x, y, config.height_m / 2]))
    proximity = ProximityProperties()
    AddContactMaterial(friction=CoulombFriction(
        scenario.table_friction, scenario.table_friction),
        properties=proximity)
    shape = Cylinder(config.radius_m, config.height_m)
    plant.RegisterCollisionGeometry(body, RigidTransform(), shape, "post",
                                    proximity)
    plant.RegisterVisualGeometry(body, RigidTransform(), shape,
                                 "post_visual", np.array([0.5, 0.5, 0.5, 1.0]))
    return body


def _add_camera(builder: DiagramBuilder, scene_graph, scenario: Scenario):
    config = scenario.camera
    renderer = config.renderer_name
    if not scene_graph.HasRenderer(renderer):
        scene_graph.AddRenderer(
            renderer, MakeRenderEngineVtk(RenderEngineVtkParams(
                default_clear_color=[0.0, 0.0, 0.0])))
    color_camera, depth_camera = config.MakeCameras()
    X_PB = config.X_PB.GetDeterministicValue()
    sensor = builder.AddNamedSystem("camera", RgbdSensor(
        parent_id=scene_graph.world_frame_id(), X_PB=X_PB,
        color_camera=color_camera, depth_camera=depth_camera))
    builder.Connect(scene_graph.get_query_output_port(),
                    sensor.query_object_input_port())
    return CameraModel.from_config(config), sensor.color_image_output_port()


__all__ = ["AddTbasWorld", "World", "WORKING_PLANE_Z", "NUM_JOINTS",
           "ARM_LINK_NAMES", "distractor_trajectory"]
