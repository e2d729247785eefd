"""The hand's command, carried out between simulation steps, and each grasp
as the world made it (ground truth, for the record).

The planner stops the simulation when it changes its `grip_command`;
HandCommand.follow then closes or opens the world's hand (world.gripper,
physics: what lies between the fingers) and the simulation goes on. A
grasp's truth: which object, and where G held it (the hand's pose in the
object's frame), read from the plant here, never by the robot.
"""

from dataclasses import dataclass
import math

import numpy as np

from tbas_drake.world.scene import HAND_BODY_NAME
from tbas_drake.world.tools import ToolSpec

_DECIMALS = 4


@dataclass
class Grasp:
    """One grasp: the object's name, its tool file's spec, the hand's pose
    (x, y, θ) in the object's frame when it closed, and the times."""

    object: str
    spec: ToolSpec | None
    grasp_O: tuple[float, float, float]
    t_grasp_s: float
    t_release_s: float | None = None

    def held_tool(self) -> ToolSpec | None:
        """The object's spec with its parts in the grasp's G: what the
        body schema should learn."""
        return None if self.spec is None else tool_in_grip(self.spec,
                                                           self.grasp_O)

    def record(self) -> dict:
        return {"object": self.object,
                "grasp_G": [round(float(v), _DECIMALS)
                            for v in self.grasp_O],
                "t_grasp_s": round(self.t_grasp_s, 3),
                "t_release_s": None if self.t_release_s is None
                else round(self.t_release_s, 3)}


def planar_pose(X) -> tuple[float, float, float]:
    """(x, y, θ about z) of a RigidTransform that turns about z only."""
    p = X.translation()
    R = X.rotation().matrix()
    return float(p[0]), float(p[1]), math.atan2(R[1, 0], R[0, 0])


def tool_in_grip(spec: ToolSpec, grasp_O) -> ToolSpec:
    """`spec` with its parts moved from the object's frame O into the frame
    G at `grasp_O` = (x, y, θ), G's pose in O."""
    x, y, theta = grasp_O
    c, s = math.cos(theta), math.sin(theta)
    # p_G = R(θ)ᵀ (p_O − o), applied to the outline whole: parts moved one
    # by one would part by rounding where they meet. Its one part is the
    # outline (for scoring; not a plant body).
    R_GO = np.array([[c, s], [-s, c]])
    ring = np.asarray(spec.shape_G.exterior.coords)[:-1]
    return ToolSpec(name=spec.name, color=spec.color,
                    thickness_m=spec.thickness_m,
                    parts=((ring - [x, y]) @ R_GO.T,),
                    mass_kg=spec.mass_kg, source=spec.source)


class HandCommand:
    """Follows the planner's `grip_command` with the world's hand; the
    first `stuck_opens` commands to open it leave it shut (a jammed
    gripper, GripperConfig)."""

    def __init__(self, handles, stuck_opens: int = 0):
        self._world = handles.world
        self._planner = handles.systems["planner"]
        self.grasps: list[Grasp] = []
        self._closed = False
        self._stuck_opens = stuck_opens

    def follow(self, root_context) -> bool:
        """Closes or opens the hand if the command changed since; True if
        it did (the simulation goes on), False if nothing was to do."""
        world = self._world
        if world.gripper is None:
            return False
        command = self._planner.GetOutputPort("grip_command").Eval(
            self._planner.GetMyContextFromRoot(root_context))[0] > 0.5
        if command == self._closed:
            return False
        self._closed = command
        plant = world.plant
        plant_context = plant.GetMyMutableContextFromRoot(root_context)
        geometry_context = world.scene_graph.GetMyMutableContextFromRoot(
            root_context)
        t = float(root_context.get_time())
        if command:
            self._close(plant, plant_context, geometry_context, t)
        elif self._stuck_opens > 0 and world.gripper.held(plant_context):
            self._stuck_opens -= 1  # the fingers stay shut
        elif world.gripper.open(plant, plant_context,
                                geometry_context) is not None:
            self.grasps[-1].t_release_s = t
        return True

    def _close(self, plant, plant_context, geometry_context, t: float):
        world = self._world
        name = world.gripper.close(plant, plant_context, geometry_context)
        if name is None:
            return
        item = next(o for o in world.rack if o.name == name)
        hand = plant.GetBodyByName(HAND_BODY_NAME, world.arm)
        X_OG = (plant.EvalBodyPoseInWorld(plant_context, item.body).inverse()
                @ plant.EvalBodyPoseInWorld(plant_context, hand))
        self.grasps.append(Grasp(name, item.tool, planar_pose(X_OG), t))


__all__ = ["Grasp", "HandCommand", "planar_pose", "tool_in_grip"]
