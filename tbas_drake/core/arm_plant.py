"""The bare arm as a MultibodyPlant model: models/arm.sdf, the robot's own
model of its body. The world builds its arm from the same file; the motion
planner's collision model and the payload check build theirs from it."""

from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from tbas_drake.core.arm_model import WORKING_PLANE_Z
from tbas_drake.core.paths import MODELS_DIR


def AddArm(plant: MultibodyPlant, parser: Parser | None = None):
    """Adds models/arm.sdf to `plant` with its base welded to the world at
    the working plane; returns the arm's model instance."""
    parser = parser or Parser(plant)
    if not parser.package_map().Contains("tbas_drake"):
        parser.package_map().Add("tbas_drake", str(MODELS_DIR))
    (arm,) = parser.AddModelsFromUrl("package://tbas_drake/arm.sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", arm),
                     RigidTransform([0.0, 0.0, WORKING_PLANE_Z]))
    return arm
