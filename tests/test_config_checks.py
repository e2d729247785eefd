"""The checks behind the module configs' problems() (core/config_checks)."""

from dataclasses import dataclass

from tbas_drake.core.config_checks import (
    at_least_fields,
    interval,
    one_of,
    positive_fields,
    within,
    within_range,
)


@dataclass
class Example:
    a: float = 1.0
    b: float = 0.0
    n: int = 2


def test_each_check_names_the_field_the_rule_and_the_value():
    config = Example()
    assert positive_fields(config, "a") == []
    assert positive_fields(config, "a", "b") == [
        "b: must be positive, got 0.0"]
    assert at_least_fields(config, 0, "a", "b") == []
    assert at_least_fields(config, 3, "n") == ["n: must be at least 3, got 2"]
    assert within_range("a", 1.0, 0, 1, high_included=True) == []
    assert within_range("a", 1.0, 0, 1, high_included=False) == [
        "a: must be in (0, 1), got 1.0"]
    assert within_range("b", 0.0, 0, 1, high_included=True) == [
        "b: must be in (0, 1], got 0.0"]
    assert interval("x_range", [0.2, 0.1]) == [
        "x_range: must be [low, high] with low < high, got [0.2, 0.1]"]
    assert one_of("bias_model", "x", ("auto", "none")) == [
        "bias_model: must be one of auto, none, got 'x'"]
    assert within("grid", ["cell_m: must be positive, got 0"]) == [
        "grid.cell_m: must be positive, got 0"]
    # NaN fails every rule.
    config.a = float("nan")
    assert positive_fields(config, "a") == ["a: must be positive, got nan"]
    assert at_least_fields(config, 0, "a") == [
        "a: must be at least 0, got nan"]
