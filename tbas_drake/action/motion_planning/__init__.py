"""Motion planning for the arm with an assimilated tool, from the robot's
own model only: the bare arm (models/arm.sdf and ArmParameters) plus the
tool polygon it learned, never the plant of the world.

- kinematics: planar inverse kinematics of the 3-link arm, closed form,
  within the joint limits, and hand poses that put a point of the tool
  somewhere.
- collision: a small RobotDiagram (arm, learned tool, vertical cylinder
  obstacles) with Drake's SceneGraphCollisionChecker.
- rrt_connect: RRT-Connect in joint space (OMPL), seeded, bounded by a
  number of state checks, simplified.
- timing: time parameterisation of joint paths (rest-to-rest quintic
  segments within velocity and acceleration limits) and the desired state
  of a trajectory.
- cartesian: straight-line Cartesian "pulls" of a tool point.

Frames: W is the world (z up, base at the origin, working plane
z = WORKING_PLANE_Z); G is the grip frame at the tip of link 3, x along the
hand. A planar pose is (x, y, φ) with φ = q1 + q2 + q3. `point_G` is a
point of the tool in G; `normal_G` a unit direction in G.
"""
