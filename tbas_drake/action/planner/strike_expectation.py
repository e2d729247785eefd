"""What a strike is expected to do, and the choice between actions by it.

A strike's expectation is the probability, over the likelihood of where
the target is and the memory's spread of how far it slides, that it ends
clear of the screen and within the bare hand's reach (`strike_success`);
each cell's slide is the one the strike's run delivers where its face
meets a target there (`StrikeRecall`). A strike too weak to clear the
screen alone is valued as the first of a chain (`strike_chain`). The
planner takes the action with the higher probability per second of
simulated time (`choose_action`)."""

from dataclasses import dataclass, replace
import math

import numpy as np
from scipy.stats import norm

from tbas_drake.action.planner.estimates import CLEAR_OF_SCREEN_M, cell_centers
from tbas_drake.action.planner.strikes import strike_impulse_Ns
from tbas_drake.core.messages import Likelihood
from tbas_drake.sensation.associative_memory import (
    AssociativeMemory,
    DisplacementPrediction,
    predict,
)

# A strike aims to slide the target this many σ beyond the least slide
# that clears the screen (and no farther than it may slide).
_AIM_SIGMAS = 1.5
# Cells of the likelihood below this share of its peak are left out of
# the expectation (they hold almost no mass).
_NEGLIGIBLE_CELL = 1e-4
# A slide's σ is at least this (a memory that claims none), and a sum of
# probabilities this small is none.
_MIN_SIGMA_M = 1e-9
_TINY = 1e-300


@dataclass(frozen=True)
class ActionOption:
    """An action the planner may take, as the choice rule sees it: its
    kind, the probability that the target ends clear of the screen and
    within the bare hand's reach, and the simulated time it takes."""

    kind: str
    probability: float
    duration_s: float
    strikes: int = 1  # a strike chain's length (1: one action)

    @property
    def rate_per_s(self) -> float:
        return self.probability / self.duration_s if (
            self.duration_s > 0) else 0.0


def choose_action(options: list[ActionOption],
                  min_probability: float) -> ActionOption | None:
    """The option with the highest probability of success per second
    among those at least `min_probability` likely to succeed; ties: the
    first listed. None when none is."""
    best = None
    for option in options:
        if option.probability < min_probability:
            continue
        if best is None or option.rate_per_s > best.rate_per_s:
            best = option
    return best


def _clearing_slides(setup, points, direction) -> np.ndarray:
    """clearing_slide_m for each row of `points` (n, 2)."""
    clear = setup.target_radius_m + CLEAR_OF_SCREEN_M
    low = np.array([setup.blinder_x[0] - clear, setup.blinder_y[0] - clear])
    high = np.array([setup.blinder_x[1] + clear, setup.blinder_y[1] + clear])
    p, d = np.atleast_2d(np.asarray(points, float)), np.asarray(direction,
                                                                float)
    slides = np.full(len(p), math.inf)
    for k in range(2):
        if d[k] != 0.0:
            edge = high[k] if d[k] > 0 else low[k]
            slides = np.minimum(slides, (edge - p[:, k]) / d[k])
    outside = np.any((p <= low) | (p >= high), axis=1)
    return np.where(outside, 0.0, slides)


def clearing_slide_m(setup, point, direction) -> float:
    """How far a target centred at `point` slides along the unit
    `direction` before it lies wholly clear of the screen (the screen
    grown by the target's radius and CLEAR_OF_SCREEN_M); 0 when it
    already is; inf when the line never leaves it."""
    return float(_clearing_slides(setup, [point], direction)[0])


def _reach_slides(setup, points, direction) -> np.ndarray:
    """For each row of `points`, how far a target there slides along the
    unit `direction` before its centre lies within the bare hand's reach
    (less CLEAR_OF_SCREEN_M): 0 when it already does, inf when the line
    never comes that near the base."""
    reach = setup.bare_reach_m - CLEAR_OF_SCREEN_M
    p, d = np.atleast_2d(np.asarray(points, float)), np.asarray(direction,
                                                                float)
    along = p @ d
    gap = np.sum(p * p, axis=1) - reach**2
    disc = along**2 - gap
    entry = np.where(disc >= 0, -along - np.sqrt(np.maximum(disc, 0.0)),
                     math.inf)
    return np.where(gap <= 0, 0.0, np.where(entry >= 0, entry, math.inf))


def least_slide_m(setup, point, direction) -> float:
    """The least slide along `direction` that leaves a target at `point`
    both wholly clear of the screen and within the bare hand's reach."""
    return float(max(_clearing_slides(setup, [point], direction)[0],
                     _reach_slides(setup, [point], direction)[0]))


def furthest_slide_m(setup, point, direction) -> float:
    """How far a target may slide along `direction` and still end within
    the bare hand's reach on this side of the base: to the line's point
    closest to the base (past it, it would run into the robot)."""
    p, d = np.asarray(point, float), np.asarray(direction, float)
    return max(0.0, float(-p @ d))


def slide_probability(prediction: DisplacementPrediction, low_m,
                      high_m):
    """P(low ≤ s ≤ high) for the slide s ~ N(mean, σ²) (0 where
    high ≤ low); elementwise for arrays."""
    return normal_interval(prediction.mean_m, prediction.sigma_m, low_m,
                           high_m)


def normal_interval(mean_m, sigma_m, low_m, high_m):
    """P(low ≤ s ≤ high) for s ~ N(mean, σ²), elementwise (0 where
    high ≤ low)."""
    low, high = np.asarray(low_m, float), np.asarray(high_m, float)
    mean = np.asarray(mean_m, float)
    sigma = np.maximum(np.asarray(sigma_m, float), _MIN_SIGMA_M)
    probability = norm.cdf((high - mean) / sigma) - norm.cdf(
        (low - mean) / sigma)
    probability = np.where(high > low, probability, 0.0)
    return float(probability) if probability.ndim == 0 else probability


@dataclass(frozen=True)
class StrikeRecall:
    """What a strike does to a target met `offset` beyond where it was
    aimed (along the push; negative: short of it): the face meets it
    `gap_m + offset` into its run, at the speed its planned motion has
    there (`travel_m`, `speed_m_s`: samples of the run; none beyond its
    end), and the memory recalls the slide of the impulse that speed
    delivers against `effective_mass_kg`."""

    memory: AssociativeMemory
    gap_m: float
    travel_m: np.ndarray
    speed_m_s: np.ndarray
    effective_mass_kg: float
    target_mass_kg: float
    # The relative spread of the impulse a planned strike delivers (its
    # slide's, s ∝ J², twice it), added to the memory's σ.
    delivery_spread: float = 0.0

    def __call__(self, offsets_m) -> tuple[np.ndarray, np.ndarray]:
        """(mean, σ) of the slide for each offset."""
        at = self.gap_m + np.asarray(offsets_m, float)
        speed = np.interp(at, self.travel_m, self.speed_m_s, left=0.0,
                          right=0.0)
        recalls = [predict(self.memory, [strike_impulse_Ns(
            v, self.effective_mass_kg, self.target_mass_kg), 0.0])
            for v in speed]
        mean = np.array([r.mean_m for r in recalls])
        return mean, with_delivery(np.array([r.sigma_m for r in recalls]),
                                   mean, self.delivery_spread)


def with_delivery(sigma_m, mean_m, delivery_spread: float):
    """The memory's σ of a slide with the spread of the impulse delivered
    added: √(σ² + (2·spread·mean)²) (s ∝ J²)."""
    return np.sqrt(np.square(sigma_m)
                   + np.square(2.0 * delivery_spread * np.asarray(mean_m)))


def impulse_for_slide(memory: AssociativeMemory, slide_m: float) -> float:
    """The impulse the memory says slides the target `slide_m`: its
    recall s = a·|J|² inverted."""
    return math.sqrt(max(slide_m, 0.0) / memory.a_m_per_N2s2)


def aimed_slide_m(memory: AssociativeMemory, low_m: float,
                  high_m: float, delivery_spread: float = 0.0) -> float:
    """The slide a strike aims for: _AIM_SIGMAS σ beyond the least that
    clears the screen (σ the memory's spread there, with the delivery's),
    at most halfway between that and the furthest it may slide."""
    sigma = float(with_delivery(predict(
        memory, [impulse_for_slide(memory, low_m), 0.0]).sigma_m, low_m,
        delivery_spread))
    return min(low_m + _AIM_SIGMAS * sigma, 0.5 * (low_m + high_m))


def _met_cells(likelihood: Likelihood, aim_W, direction,
               face_span_m: tuple[float, float]):
    """(cell centres, their mass, the map's whole mass) of the
    likelihood's cells that a face reaching `face_span_m` to either side
    of `aim_W`, across the push along `direction`, meets."""
    P = likelihood.probability
    cx, cy = cell_centers(likelihood)
    keep = P > _NEGLIGIBLE_CELL * P.max()
    u = np.asarray(direction, float)
    n = np.array([-u[1], u[0]])
    cells = np.column_stack([cx[keep], cy[keep]])
    across = (cells - np.asarray(aim_W, float)) @ n
    met = (-face_span_m[0] <= across) & (across <= face_span_m[1])
    return cells[met], P[keep][met], max(float(P.sum()), _TINY)


def strike_success(setup, likelihood: Likelihood, aim_W, direction,
                   face_span_m: tuple[float, float],
                   prediction: DisplacementPrediction | StrikeRecall,
                   blocked_at_m: float = math.inf) -> float:
    """The probability that a strike aimed at `aim_W` along `direction`
    with a face reaching `face_span_m` (to either side of the aim, across
    the push) leaves the target clear of the screen and within reach:
    the likelihood's mass over cells the face meets, each weighted by the
    probability that the recalled slide takes it from there into the
    region (and no farther than `blocked_at_m`, where the robot's own arm
    or tool would stop it). The recall is one `prediction` for every
    cell, or a StrikeRecall: then each cell's, for where along its run
    the face meets a target there."""
    cells, mass, total = _met_cells(likelihood, aim_W, direction,
                                    face_span_m)
    if not len(cells):
        return 0.0
    u = np.asarray(direction, float)
    furthest = np.maximum(0.0, -(cells @ u))
    least = np.maximum(_clearing_slides(setup, cells, u),
                       _reach_slides(setup, cells, u))
    mean, sigma = _recalled(prediction, (cells - np.asarray(aim_W)) @ u)
    inside = normal_interval(mean, sigma, least,
                             np.minimum(blocked_at_m, furthest))
    return float(np.sum(mass * inside) / total)


def _recalled(prediction, offsets_m):
    if isinstance(prediction, StrikeRecall):
        return prediction(offsets_m)
    ones = np.ones(len(offsets_m))
    return prediction.mean_m * ones, prediction.sigma_m * ones


def strike_chain(setup, memory: AssociativeMemory, likelihood: Likelihood,
                 aim_W, direction, face_span_m: tuple[float, float],
                 prediction: DisplacementPrediction, blocked_at_m: float,
                 duration_s: float,
                 recall_at: StrikeRecall | None = None,
                 delivery_spread: float = 0.0) -> ActionOption | None:
    """A strike too weak to clear the screen alone, valued as the first
    of a chain of strikes along `direction`: each slides the target the
    recalled mean of this one (`prediction`, at the aim), the last aims
    past the least slide left as a single strike does (aimed_slide_m).
    Its probability is the chance that this strike does its part (over
    the cells the face meets, that the slide from there, recalled by
    `recall_at` when given, is at least its mean less 2σ) times the last
    strike's recalled chance of ending in the region (the strikes between
    are planned again on the map the memory has moved); its time is that
    of this strike, once per strike. None when one strike clears, or the
    slide would run into the arm or tool (within 2σ), or it does not
    slide at all."""
    step, sigma = prediction.mean_m, prediction.sigma_m
    least = least_slide_m(setup, aim_W, direction)
    furthest = min(furthest_slide_m(setup, aim_W, direction), blocked_at_m)
    if not (0.0 < step < least) or step + 2.0 * sigma >= blocked_at_m:
        return None
    more = math.ceil((least - step) / step)
    covered = more * step  # by this strike and the more − 1 full ones
    last_low, last_high = least - covered, furthest - covered
    if last_high <= last_low:
        return None
    last = predict(memory, [impulse_for_slide(
        memory, aimed_slide_m(memory, last_low, last_high,
                              delivery_spread)), 0.0])
    last = replace(last, sigma_m=float(with_delivery(
        last.sigma_m, last.mean_m, delivery_spread)))
    cells, mass, total = _met_cells(likelihood, aim_W, direction,
                                    face_span_m)
    if not len(cells):
        return None
    mean, spread = _recalled(recall_at or prediction,
                             (cells - np.asarray(aim_W)) @ direction)
    does_its_part = normal_interval(mean, spread, step - 2.0 * sigma,
                                    math.inf)
    probability = float(np.sum(mass * does_its_part) / total) * (
        slide_probability(last, last_low, last_high))
    return ActionOption("strike", probability, (1 + more) * duration_s,
                        strikes=1 + more)
