"""The evaluation's oracle for "within reach", for scoring only: how far
from the base a target can be pulled in by a tool's TRUE outline, by brute
force over the arm's joint angles (none of the planner's code)."""

import numpy as np

# A pull counts when a straight push brings the target this much closer.
PULL_GAIN_M = 0.04
# The longest straight push the oracle tries.
PULL_TRAVEL_M = 0.4
# The grid of elbow and wrist angles; at these defaults the reach is within
# about 1 mm of a grid twice as fine.
POSE_STEP_RAD = 0.02
# Target positions along each face of the outline.
CONTACT_SPACING_M = 0.005
# The steps in which a push is followed.
TRAVEL_STEP_M = 0.005
# An edge shorter than this is a repeated vertex, not a face.
MIN_EDGE_M = 1e-6
# A disk this close to touching the outline still clears it (rounding).
CLEARANCE_SLACK_M = 1e-6
# Rounding slack of the angle grid: its upper limit is on it, and a q2 this
# close to 0 is the arm straight.
ANGLE_SLACK_RAD = 1e-12
# Poses per chunk of pull_search, and (pose, contact) pairs per batch.
_POSE_CHUNK = 4096
_PAIR_BATCH = 2048


def _outline_contacts_G(shape_G, radius_m: float, spacing_m: float):
    """Where a disk of `radius_m` can rest against the outline from
    outside: (centres, outward normals) in G, one per `spacing_m` along
    every edge (edge interiors; corners are not pushing faces), kept only
    where the disk clears the whole outline (a pocket narrower than the
    disk has no such place)."""
    import shapely
    from shapely.geometry.polygon import orient

    ring = np.asarray(orient(shape_G, 1.0).exterior.coords)
    centres, normals = [], []
    for a, b in zip(ring[:-1], ring[1:]):
        length = float(np.linalg.norm(b - a))
        if length < MIN_EDGE_M:
            continue
        tangent = (b - a) / length
        normal = np.array([tangent[1], -tangent[0]])  # outward, CCW ring
        count = max(1, int(round(length / spacing_m)))
        s = (np.arange(count) + 0.5) / count
        points = a + np.outer(s, b - a)
        centres.append(points + radius_m * normal)
        normals.append(np.tile(normal, (count, 1)))
    centres, normals = np.vstack(centres), np.vstack(normals)
    clear = shapely.distance(shape_G, shapely.points(centres))
    keep = clear >= radius_m - CLEARANCE_SLACK_M
    return centres[keep], normals[keep]


def _wrist_ik_ok(hand_xy, phi, branch, link_lengths, q_lower, q_upper):
    """Whether G at (hand_xy, phi) (arrays (..., 2) and (...)) has joint
    angles within the elbow's and wrist's limits on the elbow branch
    `branch` (+1 or -1): the law of cosines at the wrist point."""
    L1, L2, L3 = link_lengths
    wrist = hand_xy - L3 * np.stack([np.cos(phi), np.sin(phi)], axis=-1)
    d2 = np.sum(wrist**2, axis=-1)
    c2 = (d2 - L1**2 - L2**2) / (2 * L1 * L2)
    inside = np.abs(c2) <= 1.0
    q2 = branch * np.arccos(np.clip(c2, -1.0, 1.0))
    q1 = np.arctan2(wrist[..., 1], wrist[..., 0]) - np.arctan2(
        L2 * np.sin(q2), L1 + L2 * np.cos(q2))
    q3 = np.angle(np.exp(1j * (phi - q1 - q2)))
    return (inside & (q2 >= q_lower[1]) & (q2 <= q_upper[1])
            & (q3 >= q_lower[2]) & (q3 <= q_upper[2]))


def pull_reach_m(shape_G, target_radius_m: float, **kwargs) -> float:
    """The evaluation's oracle for "within reach": the farthest distance
    from the base at which a target's centre can be pulled in by the tool's
    TRUE outline `shape_G` (a shapely polygon in G) held by the arm of
    `link_lengths` and joint limits `q_lower`, `q_upper`.

    Brute force over the arm, not the planner's face search: every elbow
    and wrist angle (q2, q3) on a grid of `step_rad` within their limits
    (q1 = 0: joint 1 turns the whole picture about the base, so a reach is
    a distance; its limits are not modelled: for the evaluation's targets,
    63–117° from the x axis, the built-in tools' farthest poses need q1
    between 1.25 and 2.2 rad, well within them) gives a hand pose by forward
    kinematics. At each pose, a target disk resting against each face of
    the outline from outside (edge points every `spacing_m`, the disk
    clear of the outline) is pushed when the tool moves straight along the
    face's outward normal, the hand's angle held; the push is followed in
    steps of `travel_step_m` for as long as the arm can follow it (the
    law of cosines at the wrist: the wrist within the first two links'
    annulus, elbow and wrist within their limits, the elbow on the branch
    it started on), up to `max_travel_m`. The pose pulls when the target's
    centre comes at least `min_gain_m` closer to the base. The reach is
    the largest starting distance of any pose that pulls; 0 if none does.
    At the defaults it is within about 1 mm of a grid twice as fine.
    Not modelled: collisions of the arm or the tool with the target or the
    screen on the way there, friction along the face.

    Keyword arguments: link_lengths, q_lower, q_upper (required), step_rad,
    spacing_m, travel_step_m, min_gain_m, max_travel_m (see pull_search)."""
    found = pull_search(shape_G, target_radius_m, **kwargs)
    return 0.0 if found is None else found[0]


def _pose_grid(link_lengths, q_lower, q_upper, step_rad: float):
    """Every (q2, q3) of the grid within the limits, q1 = 0, the arm
    straight on both elbow branches: (q2, q3, branch, phi, hand) arrays."""
    L1, L2, L3 = link_lengths
    q2 = np.arange(q_lower[1], q_upper[1] + ANGLE_SLACK_RAD, step_rad)
    q3 = np.arange(q_lower[2], q_upper[2] + ANGLE_SLACK_RAD, step_rad)
    q2, q3 = (a.ravel() for a in np.meshgrid(q2, q3, indexing="ij"))
    # The elbow's branch: q2 = 0 (the arm straight) may bend either way.
    straight = np.abs(q2) < ANGLE_SLACK_RAD
    branch = np.concatenate([np.where(q2 < 0, -1.0, 1.0),
                             -np.ones(straight.sum())])
    q2 = np.concatenate([q2, q2[straight]])
    q3 = np.concatenate([q3, q3[straight]])
    theta2 = q2
    phi = q2 + q3
    hand = np.stack([L1 + L2 * np.cos(theta2) + L3 * np.cos(phi),
                     L2 * np.sin(theta2) + L3 * np.sin(phi)], axis=-1)
    return q2, q3, branch, phi, hand


def pull_search(shape_G, target_radius_m: float, *, link_lengths,
                q_lower, q_upper, step_rad: float = POSE_STEP_RAD,
                spacing_m: float = CONTACT_SPACING_M,
                travel_step_m: float = TRAVEL_STEP_M,
                min_gain_m: float = PULL_GAIN_M,
                max_travel_m: float = PULL_TRAVEL_M):
    """pull_reach_m's search: (reach, (q2, q3), target centre in W with
    q1 = 0) of the farthest pose that pulls, or None."""
    L1, L2, L3 = (float(v) for v in link_lengths)
    q_lower = np.asarray(q_lower, float)
    q_upper = np.asarray(q_upper, float)
    centres_G, normals_G = _outline_contacts_G(shape_G, target_radius_m,
                                               spacing_m)
    if not len(centres_G):
        return None
    q2, q3, branch, phi, hand = _pose_grid((L1, L2, L3), q_lower, q_upper,
                                           step_rad)
    travels = np.arange(1, int(round(max_travel_m / travel_step_m)) + 1) * (
        travel_step_m)
    # Poses a chunk at a time (all of them at once would hold about 1 GB);
    # the pulls are tried farthest first, and an equal distance keeps the
    # earlier pose, as one global stable sort would.
    best = None
    for first in range(0, len(phi), _POSE_CHUNK):
        chunk = slice(first, first + _POSE_CHUNK)
        found = _farthest_pull(
            hand[chunk], phi[chunk], branch[chunk], centres_G, normals_G,
            travels, (L1, L2, L3), q_lower, q_upper, min_gain_m,
            beyond_m=-np.inf if best is None else best[0])
        if found is not None:
            i, centre = found[1], found[2]
            best = (found[0], (float(q2[chunk][i]), float(q3[chunk][i])),
                    centre)
    return best


def _farthest_pull(hand, phi, branch, centres_G, normals_G, travels,
                   link_lengths, q_lower, q_upper, min_gain_m, beyond_m):
    """Among these poses, the farthest target (beyond `beyond_m`) whose
    push along the face's normal the arm follows to a gain of at least
    `min_gain_m`: (distance, pose index, centre in W), or None."""
    cos_phi, sin_phi = np.cos(phi), np.sin(phi)

    def to_W(v_G):  # (k, 2) in G -> (poses, k, 2) rotated by phi
        x = cos_phi[:, None] * v_G[None, :, 0] - sin_phi[:, None] * (
            v_G[None, :, 1])
        y = sin_phi[:, None] * v_G[None, :, 0] + cos_phi[:, None] * (
            v_G[None, :, 1])
        return np.stack([x, y], axis=-1)

    centres = hand[:, None, :] + to_W(centres_G)
    normals = to_W(normals_G)
    distance = np.linalg.norm(centres, axis=-1)
    # Only a push with an inward component can bring the target closer.
    inward = (np.einsum("pkd,pkd->pk", centres, normals) < 0) & (
        distance > beyond_m)
    pose_index, contact_index = np.nonzero(inward)
    order = np.argsort(-distance[pose_index, contact_index], kind="stable")
    pose_index, contact_index = pose_index[order], contact_index[order]
    for start in range(0, len(pose_index), _PAIR_BATCH):
        p = pose_index[start:start + _PAIR_BATCH]
        k = contact_index[start:start + _PAIR_BATCH]
        n = normals[p, k]
        c = centres[p, k]
        moved_hand = hand[p, None, :] + travels[None, :, None] * n[:, None]
        ok = _wrist_ik_ok(moved_hand, phi[p, None], branch[p, None],
                          link_lengths, q_lower, q_upper)
        # The arm follows the push up to its first unreachable step.
        followed = np.cumprod(ok, axis=1).astype(bool)
        moved = np.linalg.norm(
            c[:, None, :] + travels[None, :, None] * n[:, None], axis=-1)
        closest = np.where(followed, moved, np.inf).min(axis=1)
        gain = distance[p, k] - closest
        pulls = np.nonzero(gain >= min_gain_m)[0]
        if len(pulls):
            i = pulls[0]
            return float(distance[p[i], k[i]]), int(p[i]), c[i].copy()
    return None
