"""What every layer shares: the port message types, the robot's own model
of its bare arm and camera, planar geometry and the rules that decide ties."""
