"""Whether a tool holds the target between two of its faces (the paper's
quasi-grasp, Sec. IV), judged from the plant's ground truth for the
episode monitor: Drake's contact forces on the target and Drake's signed
distances from the target's wall to each part of the tool.

Drake's contacts alone may see a target wedged in a fork as one
contact: one resting on the end of the branch's stem between its two
prongs would lie 0.5 mm from each (by hand, models/tools/branch.yaml),
and point contact would report only the stem. So a target counts as held
between two faces when the tool touches it and two of its parts within
CAGE_PLAY_M of it (or touching) lie on sides of it more than 90° apart
in the plane.
"""

from dataclasses import dataclass

import numpy as np

# How close a part of the tool must come to the target to hold it on
# that side: 1 mm, a thirtieth of the target's radius; the target can
# then neither slip sideways nor turn out of the tool by more than that.
CAGE_PLAY_M = 0.001
# A part nearer than this touches the target: Drake's signed distance
# does not guarantee the normal of touching pairs (its sign flipped in
# this project's pulls), so the contact force says that side.
_SEPARATED_M = 1e-4


@dataclass(frozen=True)
class CageTest:
    """The geometries a cage is judged by: the target's wall and, per
    tool body (its index as an int), its parts' collision geometries."""

    target_geometry: object  # GeometryId
    tool_parts: dict  # int body index -> tuple of GeometryId
    play_m: float = CAGE_PLAY_M

    @staticmethod
    def of(plant, scene_graph, target_body,
           tool_bodies) -> "CageTest | None":
        """The test for `target_body` (None: no target) against the
        `tool_bodies` (their geometries named "..._part<i>",
        world/tools.AddToolBody's)."""
        if target_body is None or not tool_bodies:
            return None
        inspector = scene_graph.model_inspector()

        def named(body, keep):
            return tuple(g for g in plant.GetCollisionGeometriesForBody(body)
                         if keep(inspector.GetName(g)))

        walls = named(target_body, lambda name: name.endswith("target"))
        if len(walls) != 1:
            return None
        parts = {int(body.index()): named(body, lambda n: "_part" in n)
                 for body in tool_bodies}
        return CageTest(walls[0], parts)

    def holds(self, query, bodies, force_directions) -> bool:
        """Whether the tool bodies in `bodies` (ints) hold the target on
        two sides: the planar directions of the contact forces on it
        (`force_directions`, each (2,)) and of the pushes each part
        not touching it but within the play would give (Drake's nhat
        from the part toward the target), two of them more than 90°
        apart."""
        directions = [np.asarray(f, float) for f in force_directions]
        for body in bodies:
            for part in self.tool_parts.get(body, ()):
                pair = query.ComputeSignedDistancePairClosestPoints(
                    self.target_geometry, part)
                # nhat_BA_W points out of B (the part) toward A; Drake
                # guarantees it only for separated pairs (for a touching
                # one, the contact force says the side).
                if _SEPARATED_M < pair.distance <= self.play_m:
                    directions.append(np.asarray(pair.nhat_BA_W)[:2])
        return any(float(f @ g) < 0.0 for i, f in enumerate(directions)
                   for g in directions[i + 1:])
