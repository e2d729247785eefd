"""Scoring against ground truth: the episode record's perception figures.
The EpisodeMonitor, the records and the benchmarks use these; TBAS modules
never do."""

import numpy as np
from shapely.geometry import Polygon

from tbas_drake.core.messages import Contingency
from tbas_drake.perception.frame_segmentation import SELF_ID_BASE


def summarize_contingency(
    samples: list[tuple[float, Contingency]],
    *,
    swing_start_s: float,
    swing_end_s: float,
) -> dict:
    """The record's `contingency` keys from sampled Contingency values:
    tool_detected, detected_at_s (after the swing's start, in s), and, over
    the interval from detection to the swing's end, tool_correlation (the
    tool's median correlation) and max_distractor_correlation (the largest
    median of any other object that is not self); with no detection the
    interval is the whole swing."""
    if not samples:
        return {
            "tool_detected": False,
            "detected_at_s": None,
            "tool_correlation": None,
            "max_distractor_correlation": None,
        }
    final = samples[-1][1]
    detected = final.tool_id >= 0
    begin = final.detected_at_s if detected else swing_start_s
    series: dict[int, list[float]] = {}
    for t, c in samples:
        if begin - 1e-9 <= t <= swing_end_s + 1e-9:
            for obj_id, rho in zip(c.object_ids, c.correlations):
                series.setdefault(obj_id, []).append(rho)
    medians = {k: float(np.median(v)) for k, v in series.items()}
    others = [
        v for k, v in medians.items() if k != final.tool_id and k < SELF_ID_BASE
    ]
    return {
        "tool_detected": detected,
        "detected_at_s": (
            final.detected_at_s - swing_start_s if detected else None
        ),
        "tool_correlation": medians.get(final.tool_id) if detected else None,
        "max_distractor_correlation": max(others) if others else 0.0,
    }


def polygon_iou(polygon_G: np.ndarray | None, shape_G) -> float:
    """Area IoU of a learned polygon (n, 2) against a shapely shape, both
    in G (0 when there is no polygon). For scoring only."""
    if polygon_G is None or len(polygon_G) < 3:
        return 0.0
    learned = Polygon(polygon_G).buffer(0)
    union = learned.union(shape_G).area
    return float(learned.intersection(shape_G).area / union) if union else 0.0


# ------------------------------------------------- pull reach, for scoring

# A pull counts when a straight push brings the target this much closer.
PULL_GAIN_M = 0.04
# The longest straight push the oracle tries.
PULL_TRAVEL_M = 0.4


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
        if length < 1e-6:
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
    keep = clear >= radius_m - 1e-6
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


def pull_search(shape_G, target_radius_m: float, *, link_lengths,
                q_lower, q_upper, step_rad: float = 0.02,
                spacing_m: float = 0.005, travel_step_m: float = 0.005,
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
    q2 = np.arange(q_lower[1], q_upper[1] + 1e-12, step_rad)
    q3 = np.arange(q_lower[2], q_upper[2] + 1e-12, step_rad)
    q2, q3 = (a.ravel() for a in np.meshgrid(q2, q3, indexing="ij"))
    # The elbow's branch: q2 = 0 (the arm straight) may bend either way.
    straight = np.abs(q2) < 1e-12
    branch = np.concatenate([np.where(q2 < 0, -1.0, 1.0),
                             -np.ones(straight.sum())])
    q2 = np.concatenate([q2, q2[straight]])
    q3 = np.concatenate([q3, q3[straight]])
    theta2 = q2
    phi = q2 + q3
    hand = np.stack([L1 + L2 * np.cos(theta2) + L3 * np.cos(phi),
                     L2 * np.sin(theta2) + L3 * np.sin(phi)], axis=-1)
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


# Poses per chunk of pull_search, and (pose, contact) pairs per batch.
_POSE_CHUNK = 4096
_PAIR_BATCH = 2048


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


# ------------------------------------------------------- contact scoring

# Drake's tool–target contact, sampled at the monitor's contact rate,
# chatters during a pull (the target bounces on the face): samples less
# than this apart are one contact.
CONTACT_JOIN_S = 0.1
# A tool–target contact the robot should have felt: at least this impulse
# (Σ |f| Δt over its samples; 1 N for 10 ms).
MIN_CONTACT_IMPULSE_NS = 0.01
# A felt contact and a Drake contact this close in time are the same
# event (the wrist sensor's window and the solver's onset delay).
CONTACT_TIME_TOLERANCE_S = 0.05


def tool_target_events(target_contacts, *, period_s: float,
                       join_s: float = CONTACT_JOIN_S,
                       min_impulse_Ns: float = MIN_CONTACT_IMPULSE_NS):
    """The tool–target contacts that count, from Drake's point contacts
    between the tool and the target [(t, point in W, |force|), ...]
    sampled every `period_s`: samples less than `join_s` apart form one
    event, kept when its impulse (the sum of |force| × period_s over its
    samples) is at least `min_impulse_Ns`. Returns [(start_s, end_s,
    impulse_Ns)]."""
    force_at = {}
    for t, _point, force in target_contacts:
        key = round(float(t), 6)
        force_at[key] = force_at.get(key, 0.0) + float(force)
    events = []
    for t in sorted(force_at):
        if events and t - events[-1][1] < join_s:
            events[-1][1] = t
            events[-1][2] += force_at[t] * period_s
        else:
            events.append([t, t, force_at[t] * period_s])
    return [(a, b, j) for a, b, j in events if j >= min_impulse_Ns]


def score_contacts(contact_estimates, target_contacts, *, period_s: float,
                   tolerance_s: float = CONTACT_TIME_TOLERANCE_S):
    """The record's `contacts` and `contact_scoring`, scored against
    Drake's contacts between the tool and the target only.

    `contact_estimates` are the robot's (t, ContactEstimate) while it felt
    something (at the contact solver's rate), `target_contacts` Drake's
    tool–target point contacts (t, point in W, |force|) sampled every
    `period_s` (the monitor samples them at every plant step: a strike of
    1-2 ms falls between the solver's 10 ms samples).

    A felt contact (one contact_count of the solver, felt through the tool
    and located) is scored at its sample nearest in time to a tool–target
    contact sample (the middle one of ties), against the nearest
    tool–target contact point of that sample: its entry has truth_W and
    error_m. With no tool–target contact within `tolerance_s` of any of
    its samples it is a false contact (truth_W and error_m null,
    false_contact true): the robot felt the target where it was not (or
    felt the table, the distractor, its own motion). A missed contact is a
    tool–target event (tool_target_events: joined, at least
    MIN_CONTACT_IMPULSE_NS) with no sample of a felt tool contact, located
    or not, within `tolerance_s` of it.

    contact_scoring: felt (located felt contacts), scored, false_contacts,
    target_contacts (tool–target events that count), missed_contacts."""
    points_at = {}
    for t, point, _force in target_contacts:
        points_at.setdefault(round(float(t), 6), []).append(
            np.asarray(point, float)[:2])
    truth_times = np.array(sorted(points_at))
    felt_times = []
    by_contact = {}
    for t, estimate in contact_estimates:
        if estimate.on_arm:
            continue
        felt_times.append(float(t))
        if estimate.chosen_W is not None:
            by_contact.setdefault(estimate.contact_count, []).append(
                (float(t), np.asarray(estimate.chosen_W, float)[:2]))
    entries = []
    for _, samples in sorted(by_contact.items()):
        gaps = []
        for t, _ in samples:
            if len(truth_times):
                i = int(np.argmin(np.abs(truth_times - t)))
                gaps.append((abs(truth_times[i] - t), truth_times[i]))
            else:
                gaps.append((np.inf, None))
        best = min(g for g, _ in gaps)
        if best > tolerance_s + 1e-9:
            t, chosen = samples[len(samples) // 2]
            entries.append({"t_s": t, "estimate_W": chosen.tolist(),
                            "truth_W": None, "error_m": None,
                            "false_contact": True})
            continue
        ties = [k for k, (g, _) in enumerate(gaps) if g <= best + 1e-9]
        k = ties[len(ties) // 2]
        t, chosen = samples[k]
        candidates = points_at[gaps[k][1]]
        truth = min(candidates, key=lambda p: float(np.linalg.norm(
            p - chosen)))
        entries.append({"t_s": t, "estimate_W": chosen.tolist(),
                        "truth_W": truth.tolist(),
                        "error_m": float(np.linalg.norm(truth - chosen)),
                        "false_contact": False})
    events = tool_target_events(target_contacts, period_s=period_s)
    felt = np.array(sorted(felt_times))
    missed = 0
    for start, end, _ in events:
        lo = np.searchsorted(felt, start - tolerance_s - 1e-9)
        if lo >= len(felt) or felt[lo] > end + tolerance_s + 1e-9:
            missed += 1
    scored = sum(not e["false_contact"] for e in entries)
    return entries, {
        "felt": len(entries),
        "scored": scored,
        "false_contacts": len(entries) - scored,
        "target_contacts": len(events),
        "missed_contacts": missed,
    }
