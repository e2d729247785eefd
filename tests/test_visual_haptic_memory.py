"""VisualHapticMemory: the likelihood grid on synthetic evidence (camera,
negative sweep, contact, push), against hand-computed expectations."""

from dataclasses import replace
import json
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource
import pytest
import shapely

from tbas_drake.core.camera_model import CameraModel
from tbas_drake.core.messages import (
    BodySchema,
    ContactEstimate,
    Likelihood,
    Observations,
    ObservedObject,
)
from tbas_drake.experiments.scenario import load_scenario
from tbas_drake.sensation.associative_memory import (
    AssociativeMemory,
    Poke,
    SpreadStatistics,
    memory_to_dict,
    update_memory,
)
from tbas_drake.sensation.likelihood.evidence import push_convolve
from tbas_drake.sensation.likelihood.grid import GridSpec, mass_within
from tbas_drake.sensation.likelihood.sweep import (
    swept_mask,
    transform_polygon,
)
from tbas_drake.sensation.likelihood.visibility import (
    Occluder,
    occluders_from_blinder,
)
from tbas_drake.sensation.visual_haptic_memory import (
    AddVisualHapticMemory,
    VisualHapticMemory,
    VisualHapticMemoryConfig,
)

RED = (0.9, 0.1, 0.1)
RADIUS = 0.03
# A bar 0.3 m long, 2 cm wide, from the grip point along x of G.
BAR_G = np.array([[0.0, -0.01], [0.3, -0.01], [0.3, 0.01], [0.0, 0.01]])
PERIOD = 0.05


def make_memory(a=2.0, sigma0=0.002, slope=0.0, lateral=0.002):
    return AssociativeMemory(
        a_m_per_N2s2=a,
        sigma0_m=sigma0,
        sigma_slope=slope,
        lateral_sigma_m=lateral,
        target_radius_m=RADIUS,
        target_color=RED,
    )


class Rig:
    """The dut alone, its inputs fixed, stepped one update at a time."""

    def __init__(self, memory=None, **kwargs):
        kwargs.setdefault("occluders", (Occluder(),))
        kwargs.setdefault("update_period_s", PERIOD)
        self.dut = VisualHapticMemory(memory or make_memory(), **kwargs)
        self.context = self.dut.CreateDefaultContext()
        self.set(
            contact=ContactEstimate(),
            observations=Observations(),
            pose=(0.0, 0.3, 0.0),
            schema=BodySchema(),
        )
        self.simulator = Simulator(self.dut, self.context)
        self.updates = 0

    def set(self, *, contact=None, observations=None, pose=None, schema=None):
        if contact is not None:
            self.dut.GetInputPort("contact").FixValue(self.context, contact)
        if observations is not None:
            self.dut.GetInputPort("observations").FixValue(
                self.context, observations
            )
        if pose is not None:
            hand = np.zeros(9)
            hand[:3] = pose
            self.dut.GetInputPort("hand_state").FixValue(self.context, hand)
        if schema is not None:
            self.dut.GetInputPort("body_schema").FixValue(self.context, schema)

    def step(self) -> np.ndarray:
        """Runs exactly one more periodic update; returns the grid."""
        self.simulator.AdvanceTo(self.updates * PERIOD + 0.5 * PERIOD)
        self.updates += 1
        return self.dut.probability(self.context)

    def likelihood(self) -> Likelihood:
        return self.dut.GetOutputPort("likelihood").Eval(self.context)


def bar_schema():
    return BodySchema(tool_polygon_G=BAR_G.copy(), tool_id=7, assimilated=True)


def value_at(rig, p, x, y):
    i, j = rig.dut.grid.index_of((x, y))
    return p[i, j]


def mean_position(rig, p):
    X, Y = rig.dut.grid.centers()
    return np.array([np.sum(p * X), np.sum(p * Y)])


def test_initial_map_is_uniform_over_the_half_disc():
    rig = Rig()
    grid = rig.dut.grid
    assert grid.shape == (110, 200)
    X, Y = grid.centers()
    support = (Y > 0) & (np.hypot(X, Y) <= 1.1)
    p = rig.dut.probability(rig.context)
    np.testing.assert_allclose(p[support], 1.0 / support.sum())
    assert np.all(p[~support] == 0)
    likelihood = rig.likelihood()
    assert likelihood.entropy_bits == pytest.approx(math.log2(support.sum()))
    # No tool: the reach is the bare arm's 0.65 m.
    inside = support & (np.hypot(X, Y) <= 0.65)
    assert likelihood.mass_within_reach == pytest.approx(
        inside.sum() / support.sum()
    )
    # With the bar assimilated the reach grows by its extent from Go.
    rig.set(schema=bar_schema())
    rig.step()
    reach = 0.65 + math.hypot(0.3, 0.01)
    inside = support & (np.hypot(X, Y) <= reach)
    assert rig.likelihood().mass_within_reach == pytest.approx(
        inside.sum() / support.sum()
    )
    np.testing.assert_array_equal(likelihood.origin_W, [-1.0, 0.0])
    assert likelihood.cell_m == 0.01


def test_camera_seeing_no_target_leaves_only_the_screen():
    rig = Rig()
    rig.set(observations=Observations(time_s=0.0))
    p = rig.step()
    # Orthographic screen: centres x ∈ [-0.345, 0.345] (70 columns),
    # y ∈ [0.555, 0.945] (40 rows) stay possible.
    hidden = ~rig.dut.visible & rig.dut.grid.support()
    assert hidden.sum() == 70 * 40
    visible_count = rig.dut.visible.sum()
    expected_hidden = 1.0 / (hidden.sum() + 0.02 * visible_count)
    assert value_at(rig, p, 0.0, 0.75) == pytest.approx(expected_hidden)
    assert value_at(rig, p, 0.6, 0.3) == pytest.approx(0.02 * expected_hidden)
    # The same frame again is not evidence twice.
    p_again = rig.step()
    np.testing.assert_allclose(p_again, p)
    # A new frame is: after a few, the mass is under the screen.
    for k in range(1, 5):
        rig.set(observations=Observations(time_s=0.1 * k))
        p = rig.step()
    assert np.sum(p[hidden]) > 0.999


def test_projected_screen_hides_its_shadow():
    scenario = load_scenario()
    camera = CameraModel.from_config(scenario.camera)
    rig = Rig(
        camera_model=camera, occluders=occluders_from_blinder(scenario.blinder)
    )
    X, Y = rig.dut.grid.centers()
    hidden = ~rig.dut.visible & rig.dut.grid.support()
    # The camera at (0, 0.35, 2) sees the target's top (z 0.04) past the
    # screen's edges at z 0.25: x = ±0.35·1.96/1.75, y from
    # 0.35 + 0.2·1.12 to 0.35 + 0.6·1.12.
    under = hidden & (np.abs(X) < 0.6) & (Y > 0.4) & (Y < 1.1)
    assert X[under].max() == pytest.approx(0.385)
    assert Y[under].min() == pytest.approx(0.575)
    assert Y[under].max() == pytest.approx(1.015)
    # Outside the field of view (|x| > 2·tan 22° ≈ 0.79) is hidden too.
    assert hidden[rig.dut.grid.index_of((0.95, 0.2))]
    assert not hidden[rig.dut.grid.index_of((0.5, 0.3))]


def test_camera_seeing_the_target_concentrates_there():
    rig = Rig()
    target = ObservedObject(
        id=3,
        color=RED,
        center_W=np.array([0.5, 0.45]),
        axis_angle_rad=0.0,
        contour_W=np.zeros((0, 2)),
        area_m2=math.pi * RADIUS**2,
    )
    # A tool of the same colour is not the target.
    tool = ObservedObject(
        id=7,
        color=RED,
        center_W=np.array([-0.5, 0.3]),
        axis_angle_rad=0.0,
        contour_W=np.zeros((0, 2)),
        area_m2=0.01,
    )
    rig.set(
        observations=Observations(time_s=0.0, objects=[tool, target]),
        schema=bar_schema(),
    )
    rig.step()
    likelihood = rig.likelihood()
    assert np.linalg.norm(likelihood.most_likely_W - [0.5, 0.45]) < 0.0075
    # A Gaussian of σ = 1 cm holds 1 − e^{−4.5} ≈ 0.989 within 3 cm.
    assert mass_within(likelihood, (0.5, 0.45), 0.03) == pytest.approx(
        1 - math.exp(-4.5), abs=0.01
    )


def test_negative_sweep_removes_where_the_tool_passed():
    rig = Rig()
    rig.set(pose=(0.0, 0.6, 0.0), schema=bar_schema())
    rig.step()  # remembers the first pose; nothing swept yet
    rig.set(pose=(0.0, 0.7, 0.0))
    p = rig.step()
    # Swept: x ∈ [0, 0.3], y ∈ [0.59, 0.71], grown by r − margin = 0.025.
    far = value_at(rig, p, 0.155, 0.905)
    assert value_at(rig, p, 0.155, 0.655) == pytest.approx(0.02 * far)
    assert value_at(rig, p, 0.155, 0.725) == pytest.approx(0.02 * far)
    assert value_at(rig, p, 0.155, 0.745) == pytest.approx(far)  # 3.5 cm
    assert value_at(rig, p, 0.155, 0.565) == pytest.approx(0.02 * far)
    assert value_at(rig, p, 0.155, 0.555) == pytest.approx(far)  # 3.5 cm
    assert value_at(rig, p, -0.015, 0.655) == pytest.approx(0.02 * far)
    assert value_at(rig, p, -0.035, 0.655) == pytest.approx(far)
    # Corner: (0.32, 0.725) is hypot(0.02, 0.015) = 0.025 from (0.3, 0.71).
    assert value_at(rig, p, 0.315, 0.725) == pytest.approx(0.02 * far)
    assert value_at(rig, p, 0.325, 0.725) == pytest.approx(far)
    # Uniform elsewhere: the swept cells' lost mass went everywhere else.
    X, Y = rig.dut.grid.centers()
    support = rig.dut.grid.support()
    untouched = support & np.isclose(p, far, rtol=1e-9, atol=0)
    assert untouched.sum() > 0.95 * support.sum()


def test_contact_puts_the_target_on_the_far_side_of_the_face():
    rig = Rig()
    # The bar's tip face is at x = 0.305, y ∈ [0.695, 0.715].
    rig.set(
        pose=(0.005, 0.705, 0.0),
        schema=bar_schema(),
        contact=ContactEstimate(
            time_s=0.0,
            in_contact=True,
            chosen_W=np.array([0.305, 0.705]),
            force_W=np.array([1.0, 0.0]),
        ),
    )
    p = rig.step()
    likelihood = rig.likelihood()
    np.testing.assert_allclose(
        likelihood.most_likely_W, [0.335, 0.705], atol=1e-9
    )
    peak = value_at(rig, p, 0.335, 0.705)
    # (0.335, 0.725): nearest polygon point is the corner (0.305, 0.715),
    # d = hypot(0.03, 0.01), 1 cm from the contact point.
    d = math.hypot(0.03, 0.01)
    expected = math.exp(
        -0.5 * ((d - RADIUS) / 0.01) ** 2 - 0.5 * (0.01 / 0.015) ** 2
    )
    assert value_at(rig, p, 0.335, 0.725) / peak == pytest.approx(expected)
    # One centimetre further out along the normal.
    assert value_at(rig, p, 0.345, 0.705) / peak == pytest.approx(
        math.exp(-0.5)
    )
    # Nothing inside the tool or on its near side.
    assert value_at(rig, p, 0.255, 0.705) / peak < 1e-5
    # The arc wraps round the 2 cm wide tip (the contact point is known to
    # about 1.5 cm), all of it within 7 cm.
    assert mass_within(likelihood, (0.335, 0.705), 0.05) > 0.6
    assert mass_within(likelihood, (0.335, 0.705), 0.07) > 0.95
    assert likelihood.entropy_bits < 8.0


def test_push_moves_the_probability_by_the_recalled_displacement():
    rig = Rig(make_memory(a=2.0))
    touching = ContactEstimate(
        time_s=0.0,
        in_contact=True,
        chosen_W=np.array([0.305, 0.705]),
        force_W=np.array([1.0, 0.0]),
    )
    rig.set(pose=(0.005, 0.705, 0.0), schema=bar_schema(), contact=touching)
    before = mean_position(rig, rig.step())
    # Released: the tool gave the target an impulse (0.2, 0) N·s, so it was
    # pushed along +x by a·J² = 2 · 0.04 = 0.08 m.
    rig.set(
        contact=ContactEstimate(
            time_s=0.05,
            in_contact=False,
            chosen_W=np.array([0.305, 0.705]),
            impulse_W=np.array([0.2, 0.0]),
            contact_count=1,
        )
    )
    after = mean_position(rig, rig.step())
    np.testing.assert_allclose(after - before, [0.08, 0.0], atol=0.002)
    assert (
        np.linalg.norm(rig.likelihood().most_likely_W - [0.335 + 0.08, 0.705])
        < 0.011
    )


def test_short_poke_between_updates_still_counts():
    rig = Rig(make_memory(a=2.0))
    rig.set(pose=(0.005, 0.705, 0.0), schema=bar_schema())
    rig.step()
    # The contact began and ended between two updates: only its point, the
    # push direction and the impulse are known.
    rig.set(
        contact=ContactEstimate(
            time_s=0.05,
            in_contact=False,
            chosen_W=np.array([0.305, 0.705]),
            impulse_W=np.array([0.1, 0.1]),
            contact_count=1,
        )
    )
    p = rig.step()
    u = np.array([1.0, 1.0]) / math.sqrt(2)
    expected = np.array([0.305, 0.705]) + (RADIUS + 2.0 * 0.02) * u
    np.testing.assert_allclose(mean_position(rig, p), expected, atol=0.003)


def test_push_convolve_shifts_a_point_mass_by_whole_cells():
    grid = GridSpec()
    p = np.zeros(grid.shape)
    i, j = grid.index_of((0.1, 0.5))
    p[i, j] = 1.0
    out = push_convolve(p, grid, (0.0, -1.0), 0.12, 0.0, 0.0)
    assert out[i - 12, j] == pytest.approx(1.0)
    spread = push_convolve(p, grid, (1.0, 0.0), 0.10, 0.02, 0.0)
    X, Y = grid.centers()
    mean_x = np.sum(spread * X)
    std_x = math.sqrt(np.sum(spread * (X - mean_x) ** 2))
    assert mean_x == pytest.approx(0.105 + 0.10, abs=1e-3)
    assert std_x == pytest.approx(0.02, rel=0.1)
    assert np.sum(spread) == pytest.approx(1.0)


def test_conflicting_evidence_stays_a_distribution():
    rig = Rig()
    # A contact in the open, where the camera shows no target.
    rig.set(
        observations=Observations(time_s=0.0),
        pose=(0.2, 0.2, 0.0),
        schema=bar_schema(),
        contact=ContactEstimate(
            time_s=0.0, in_contact=True, chosen_W=np.array([0.5, 0.2])
        ),
    )
    p = rig.step()
    assert np.all(np.isfinite(p)) and np.sum(p) == pytest.approx(1.0)
    assert np.linalg.norm(rig.likelihood().most_likely_W - [0.53, 0.2]) < 0.011


def test_contexts_are_independent():
    rig = Rig()
    fresh = rig.dut.CreateDefaultContext()
    rig.set(observations=Observations(time_s=0.0))
    rig.step()
    np.testing.assert_allclose(
        rig.dut.probability(fresh), rig.dut.initial_probability()
    )


def test_add_visual_haptic_memory_wires_the_ports():
    builder = DiagramBuilder()
    sources = {
        "contact": ConstantValueSource(AbstractValue.Make(ContactEstimate())),
        "observations": ConstantValueSource(
            AbstractValue.Make(Observations(time_s=0.0))
        ),
        "body_schema": ConstantValueSource(AbstractValue.Make(BodySchema())),
    }
    ports = {
        name: builder.AddSystem(s).get_output_port()
        for name, s in sources.items()
    }
    hand = builder.AddSystem(ConstantVectorSource(np.zeros(9)))
    dut = AddVisualHapticMemory(
        builder,
        contact_port=ports["contact"],
        observations_port=ports["observations"],
        hand_state_port=hand.get_output_port(),
        body_schema_port=ports["body_schema"],
        memory=make_memory(),
    )
    builder.ExportOutput(dut.GetOutputPort("likelihood"), "likelihood")
    builder.ExportOutput(dut.GetOutputPort("memory"), "memory")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.15)
    likelihood = diagram.GetOutputPort("likelihood").Eval(
        simulator.get_context()
    )
    assert likelihood.time_s == pytest.approx(0.1)
    # No blow felt: the memory is the one it was given.
    assert same_memory(diagram.GetOutputPort("memory").Eval(
        simulator.get_context()), make_memory())
    # One camera frame: the screen's 2800 cells keep 1/(2800 + 0.02·N_v)
    # each, the N_v visible cells 0.02 of that.
    visible = dut.visible.sum()
    hidden = 1.0 / (2800 + 0.02 * visible)
    expected = -(
        2800 * hidden * math.log2(hidden)
        + visible * 0.02 * hidden * math.log2(0.02 * hidden)
    )
    assert likelihood.entropy_bits == pytest.approx(expected, rel=1e-6)


def test_push_follows_the_impulse_without_a_tool_polygon():
    # Before assimilation there is no polygon to check the sign against:
    # the ContactLineSolver's impulse is what the target received.
    rig = Rig(make_memory(a=2.0))
    rig.step()
    rig.set(
        contact=ContactEstimate(
            time_s=0.05,
            in_contact=False,
            chosen_W=np.array([0.305, 0.705]),
            impulse_W=np.array([0.0, -0.2]),
            contact_count=1,
        )
    )
    p = rig.step()
    expected = np.array([0.305, 0.705 - RADIUS - 0.08])
    np.testing.assert_allclose(mean_position(rig, p), expected, atol=0.003)


def test_mass_within_counts_the_cells_whose_centres_are_near():
    # Against the whole grid's test, cell by cell (the function only looks
    # at a window around the point).
    rng = np.random.default_rng(5)
    grid = GridSpec()
    probability = rng.random(grid.shape)
    likelihood = Likelihood(origin_W=grid.origin_W, cell_m=grid.cell_m,
                            probability=probability)
    X, Y = grid.centers()
    for point, radius in (((0.1, 0.5), 0.05), ((-0.995, 0.003), 0.1),
                          ((0.333, 0.777), 0.0051), ((3.0, 3.0), 0.05)):
        near = np.hypot(X - point[0], Y - point[1]) <= radius
        assert mass_within(likelihood, point, radius) == float(
            np.sum(probability[near]))


@pytest.mark.parametrize("clearance_m", [0.0, 0.015])
def test_swept_mask_is_the_cells_near_the_tool_along_the_move(clearance_m):
    """Against distances to the posed polygons (shapely, brute force over
    the grid): only cells within a micrometre of the clearance's edge may
    differ (the grown outline is a polygon)."""
    grid = GridSpec()
    X, Y = grid.centers()
    points = shapely.points(X.ravel(), Y.ravel())
    # A hook with a pocket: a concave outline.
    polygon_G = np.array([[0.0, -0.01], [0.25, -0.01], [0.25, 0.08],
                          [0.20, 0.08], [0.20, 0.01], [0.0, 0.01]])
    rng = np.random.default_rng(3)
    for _ in range(6):
        pose_from = np.array([rng.uniform(-0.3, 0.3), rng.uniform(0.4, 0.8),
                              rng.uniform(-3, 3)])
        pose_to = pose_from + np.array([rng.uniform(-0.06, 0.06),
                                        rng.uniform(-0.06, 0.06),
                                        rng.uniform(-0.4, 0.4)])
        mask = swept_mask(grid, polygon_G, pose_from, pose_to, clearance_m)
        start = transform_polygon(polygon_G, pose_from)
        end = transform_polygon(polygon_G, pose_to)
        steps = max(1, math.ceil(np.max(np.hypot(*(end - start).T))
                                 / (0.5 * grid.cell_m)))
        swept = shapely.union_all([
            shapely.Polygon(transform_polygon(
                polygon_G, pose_from + (pose_to - pose_from) * k / steps))
            for k in range(steps + 1)])
        distance = shapely.distance(swept, points).reshape(X.shape)
        expected = distance <= clearance_m
        assert expected.sum() > 20
        differ = mask != expected
        assert np.all(np.abs(distance[differ] - clearance_m) < 1e-6)


def test_skin_contact_puts_the_target_along_the_skins_normal():
    """A touch on the bare arm: the target's centre is one radius out along
    the skin's outward normal (the skin's push), not anywhere on the ring
    round the point, and not against the tool polygon (a tool is
    assimilated, but the arm was touched); its release pushes it by
    nothing the memory knows."""
    rig = Rig(make_memory(a=2.0))
    rig.step()
    point = np.array([0.10, 0.60])
    normal = np.array([-0.6, 0.8])
    rig.set(
        schema=bar_schema(),
        pose=(0.0, 0.3, 0.0),
        contact=ContactEstimate(
            time_s=0.05,
            in_contact=True,
            on_arm=True,
            chosen_W=point,
            force_W=1.5 * normal,
            impulse_W=np.zeros(2),
        ),
    )
    p = rig.step()
    expected = point + RADIUS * normal
    np.testing.assert_allclose(mean_position(rig, p), expected, atol=0.003)
    # An isotropic Gaussian of σ = 1.5 cm there: within 2σ, 1 - e^-2.
    assert mass_within(rig.likelihood(), expected, 0.03) == pytest.approx(
        1 - math.exp(-2), abs=0.02)
    # The opposite side of the ring (inside the arm) holds next to nothing:
    # the whole ring would put about a fifth of the mass there (4 cm of its
    # 19 cm within 2 cm of that point); 4σ off the normal's, it is 0.2 %.
    assert mass_within(rig.likelihood(), point - RADIUS * normal, 0.02) < 0.01

    # Released after an impulse along the normal: not pushed. The memory
    # recalls the tool's blows; the skin's impulse (its force integrated)
    # counts pushes and squeezes alike (an 80 ms push by link 3 read
    # 0.46 N·s for a 2 cm slide: the recall said 0.92 m).
    rig.set(
        contact=ContactEstimate(
            time_s=0.1,
            in_contact=False,
            on_arm=True,
            chosen_W=point,
            impulse_W=0.2 * normal,
            contact_count=1,
        )
    )
    p = rig.step()
    np.testing.assert_allclose(mean_position(rig, p), expected, atol=0.004)


def test_a_contact_felt_but_not_localised_keeps_the_target_round_the_tool():
    """The wrist felt a contact but no point was found on the tool: the
    target touched the bar somewhere, its centre one radius from the
    outline (σ 1 cm), and the back-off after it does not clear that."""
    rig = Rig(make_memory(a=2.0))
    pose = (0.005, 0.705, 0.0)
    rig.set(pose=pose, schema=bar_schema())
    rig.step()
    rig.set(contact=ContactEstimate(time_s=0.05, in_contact=True,
                                    force_W=np.array([1.0, 0.0])))
    rig.step()
    rig.set(contact=ContactEstimate(time_s=0.1, in_contact=False,
                                    impulse_W=np.array([0.1, 0.0]),
                                    contact_count=1))
    p = rig.step()
    # Backing off 5 cm along the bar.
    for k in range(1, 6):
        rig.set(pose=(pose[0] - 0.01 * k, pose[1], 0.0))
        p = rig.step()
    X, Y = rig.dut.grid.centers()
    bar_W = shapely.Polygon(transform_polygon(BAR_G, pose))
    d = shapely.distance(bar_W, shapely.points(X, Y))
    ring = np.abs(d - RADIUS) <= 0.02  # within 2σ of the ring
    # Of a Gaussian across the ring, 2σ either side holds 95 %; the back
    # off (its clearance 2.5 cm, less than the radius) clears none of it.
    assert p[ring].sum() / p.sum() > 0.9


# The memory learning while the robot acts (sensation/memory_experience.py).
TIP_POINT = np.array([0.305, 0.705])  # on the bar's tip face at the pose
TIP_POSE = (0.005, 0.705, 0.0)
BLOW_IMPULSE = np.array([0.2, 0.0])  # along +x, the tip face's normal
# Where the blow found the target: the contact point plus one radius along
# the push.
BLOW_START = TIP_POINT + RADIUS * np.array([1.0, 0.0])
# A blow's displacement is known to the contact's radial σ (1 cm) at its
# start and the camera's seen σ (1 cm) or a touch's (1 cm) at its end.
LOCATION_SIGMA = math.hypot(0.01, 0.01)


def learning_memory():
    """a = 2, σ = 4 mm + 0.1·ŝ, var(ln a) = 0.01, and what the spread was
    learned from (10 pokes)."""
    statistics = SpreadStatistics(np.diag([1e5, 500.0]), np.array(
        [400.0, 40.0]), weight=10.0, lateral_sum_m2=4e-5)
    return replace(make_memory(a=2.0, sigma0=0.004, slope=0.1),
                   gain_log_variance=0.01, statistics=statistics,
                   num_pokes=10)


def same_memory(first, second) -> bool:
    """Equal in every field (as their files would be)."""
    return (json.dumps(memory_to_dict(first))
            == json.dumps(memory_to_dict(second)))


def target_seen(t_s, center, area=math.pi * RADIUS**2):
    return Observations(time_s=t_s, objects=[ObservedObject(
        id=3, color=RED, center_W=np.asarray(center, float),
        axis_angle_rad=0.0, contour_W=np.zeros((0, 2)), area_m2=area)])


def strike(rig, *, duration_steps=1, travel_m=0.0, on_arm=False):
    """A contact at the tip from t = 0 for `duration_steps` updates, its
    point moving `travel_m` along x, then released with BLOW_IMPULSE."""
    rig.set(pose=TIP_POSE, schema=bar_schema())
    for k in range(duration_steps):
        point = TIP_POINT + [travel_m * k / max(duration_steps - 1, 1), 0.0]
        rig.set(contact=ContactEstimate(
            time_s=k * PERIOD, in_contact=True, on_arm=on_arm,
            chosen_W=point, force_W=np.array([1.0, 0.0]), onset_s=0.0))
        rig.step()
    rig.set(contact=ContactEstimate(
        time_s=duration_steps * PERIOD, in_contact=False, on_arm=on_arm,
        chosen_W=point, impulse_W=BLOW_IMPULSE, onset_s=0.0,
        contact_count=1))
    rig.step()


def test_a_blow_is_recorded_at_release_and_learned_at_rest():
    memory = learning_memory()
    rig = Rig(memory)
    strike(rig)
    (blow,) = rig.dut.experiences(rig.context)
    assert (blow.t_onset_s, blow.t_release_s) == (0.0, PERIOD)
    np.testing.assert_allclose(blow.start_W, BLOW_START)
    np.testing.assert_array_equal(blow.impulse_W, BLOW_IMPULSE)
    # The recall at the release: 2·0.2² = 0.08 m, σ = √((0.004 + 0.1·0.08)²
    # + 0.08²·0.01) = 0.0144222.
    assert blow.predicted_displacement_m == pytest.approx(0.08)
    assert blow.predicted_sigma_m == pytest.approx(0.0144222, rel=1e-5)
    assert blow.observed_displacement_m is None
    # Seen whole at (0.402, 0.71), then 3 mm from there (within the 5 mm
    # of rest): at rest, 6.7 cm along the push from where it was struck.
    rig.set(observations=target_seen(0.10, [0.402, 0.710]))
    rig.step()
    assert rig.dut.experiences(rig.context)[0].observed_t_s is None
    rig.set(observations=target_seen(0.15, [0.402, 0.713]))
    rig.step()
    (blow,) = rig.dut.experiences(rig.context)
    assert blow.observed_displacement_m == pytest.approx(0.402 - 0.335)
    assert blow.observed_t_s == 0.15
    learned = rig.dut.learned_memory(rig.context)
    expected = update_memory(memory, Poke(
        BLOW_IMPULSE, 0.0, np.array([0.067, 0.008]), LOCATION_SIGMA))
    assert learned.a_m_per_N2s2 == pytest.approx(expected.a_m_per_N2s2)
    assert learned.online_updates == 1
    assert learned.a_m_per_N2s2 < memory.a_m_per_N2s2  # it went less far
    assert rig.dut.GetOutputPort("memory").Eval(rig.context) is learned
    # A fresh context knows nothing of it.
    fresh = rig.dut.CreateDefaultContext()
    assert same_memory(rig.dut.learned_memory(fresh), memory)
    assert rig.dut.experiences(fresh) == []
    # The next blow is recalled with what was learned.
    rig.set(contact=ContactEstimate(
        time_s=0.2, in_contact=False, chosen_W=TIP_POINT,
        impulse_W=BLOW_IMPULSE, onset_s=0.19, contact_count=2))
    rig.step()
    second = rig.dut.experiences(rig.context)[1]
    assert second.predicted_displacement_m == pytest.approx(
        learned.a_m_per_N2s2 * 0.04)


def test_a_memory_that_must_not_learn_stays_as_loaded():
    memory = learning_memory()
    rig = Rig(memory, config=VisualHapticMemoryConfig(learn_online=False))
    strike(rig)
    for t_s in (0.10, 0.15):
        rig.set(observations=target_seen(t_s, [0.402, 0.710]))
        rig.step()
    (blow,) = rig.dut.experiences(rig.context)
    assert blow.observed_displacement_m == pytest.approx(0.067)
    assert same_memory(rig.dut.learned_memory(rig.context), memory)


@pytest.mark.parametrize("contact", [
    dict(duration_steps=6),  # 0.3 s: longer than a blow's 0.25 s
    dict(duration_steps=3, travel_m=0.03),  # carried 3 cm along
    dict(on_arm=True),  # felt by the skin
])
def test_what_is_not_a_blow_is_not_recorded(contact):
    rig = Rig(learning_memory())
    strike(rig, **contact)
    assert rig.dut.experiences(rig.context) == []


def test_a_blow_is_located_by_a_later_touch_not_by_a_moving_or_hidden_target():
    rig = Rig(learning_memory())
    strike(rig)
    # Seen moving (1 cm between frames), then half hidden: not at rest,
    # not whole.
    for t_s, center, area in ((0.10, [0.39, 0.71], math.pi * RADIUS**2),
                              (0.15, [0.40, 0.71], math.pi * RADIUS**2),
                              (0.20, [0.40, 0.71], 0.5 * math.pi * RADIUS**2),
                              (0.25, [0.40, 0.71], 0.5 * math.pi * RADIUS**2)):
        rig.set(observations=target_seen(t_s, center, area))
        rig.step()
    assert rig.dut.experiences(rig.context)[0].observed_t_s is None
    # The tip (now at x = 0.375) touches it: its centre one radius out along
    # the face's normal, 0.405 - 0.335 = 7 cm along the push.
    rig.set(pose=(0.075, 0.705, 0.0), contact=ContactEstimate(
        time_s=0.3, in_contact=True, chosen_W=np.array([0.375, 0.705]),
        force_W=np.array([0.5, 0.0]), onset_s=0.3, contact_count=1))
    time_s = rig.updates * PERIOD
    rig.step()
    (blow,) = rig.dut.experiences(rig.context)
    assert blow.observed_displacement_m == pytest.approx(0.07)
    assert blow.observed_t_s == pytest.approx(time_s)
    expected = update_memory(learning_memory(), Poke(
        BLOW_IMPULSE, 0.0, np.array([0.07, 0.0]), LOCATION_SIGMA))
    assert rig.dut.learned_memory(rig.context).a_m_per_N2s2 == (
        pytest.approx(expected.a_m_per_N2s2))
