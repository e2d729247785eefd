"""The checks behind the perception configs' problems()."""

from dataclasses import dataclass

from tbas_drake.perception.config_checks import (
    must_be_at_least,
    must_be_positive,
    must_be_within,
)


@dataclass
class Example:
    a: float = 1.0
    b: float = 0.0
    n: int = 2


def test_each_check_names_the_field_the_rule_and_the_value():
    config = Example()
    assert must_be_positive(config, "a") == []
    assert must_be_positive(config, "a", "b") == [
        "b: must be positive, got 0.0"]
    assert must_be_at_least(config, 0, "a", "b") == []
    assert must_be_at_least(config, 3, "n") == ["n: must be at least 3, got 2"]
    assert must_be_within(config, "a", 0, 1, high_included=True) == []
    assert must_be_within(config, "a", 0, 1, high_included=False) == [
        "a: must be in (0, 1), got 1.0"]
    assert must_be_within(config, "b", 0, 1, high_included=True) == [
        "b: must be in (0, 1], got 0.0"]
    # NaN fails every rule.
    config.a = float("nan")
    assert must_be_positive(config, "a") == ["a: must be positive, got nan"]
    assert must_be_at_least(config, 0, "a") == [
        "a: must be at least 0, got nan"]
