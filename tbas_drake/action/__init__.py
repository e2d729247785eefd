"""Acting with the body schema: the swing, the retrieval planner, its
geometry, RRT-Connect motion planning and the computed-torque controller."""
