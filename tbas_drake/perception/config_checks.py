"""The checks behind the perception configs' problems(): each returns one
line per invalid field, naming the field, the rule and the value."""


def must_be_positive(config, *names: str) -> list[str]:
    """The fields of `names` that are not above zero."""
    return [
        f"{name}: must be positive, got {getattr(config, name)}"
        for name in names
        if not getattr(config, name) > 0
    ]


def must_be_at_least(config, least, *names: str) -> list[str]:
    """The fields of `names` below `least`."""
    return [
        f"{name}: must be at least {least}, got {getattr(config, name)}"
        for name in names
        if not getattr(config, name) >= least
    ]


def must_be_within(
    config, name: str, low: float, high: float, *, high_included: bool
) -> list[str]:
    """The field `name` unless in (low, high] (`high_included`) or
    (low, high)."""
    value = getattr(config, name)
    inside = low < value <= high if high_included else low < value < high
    if inside:
        return []
    interval = f"({low}, {high}{']' if high_included else ')'}"
    return [f"{name}: must be in {interval}, got {value}"]
