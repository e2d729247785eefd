"""The checks behind the module configs' `problems()`: each gives the
problem with one field as a short line naming it, or nothing."""


def positive(name: str, value: float) -> list[str]:
    """[] when value > 0 (NaN is not)."""
    return [] if value > 0 else [f"{name}: must be positive, got {value!r}"]


def at_least(name: str, value: float, minimum: float) -> list[str]:
    """[] when value >= minimum (NaN is not)."""
    if value >= minimum:
        return []
    return [f"{name}: must be at least {minimum}, got {value!r}"]


def at_most(name: str, value: float, maximum: float) -> list[str]:
    """[] when value <= maximum (NaN is not)."""
    if value <= maximum:
        return []
    return [f"{name}: must be at most {maximum}, got {value!r}"]


def one_of(name: str, value, options) -> list[str]:
    if value in options:
        return []
    return [f"{name}: must be one of {', '.join(options)}, got {value!r}"]


def interval(name: str, values: list[float]) -> list[str]:
    """[] when `values` is [low, high] with low < high."""
    if len(values) == 2 and values[0] < values[1]:
        return []
    return [f"{name}: must be [low, high] with low < high, got {values!r}"]


def within(prefix: str, problems: list[str]) -> list[str]:
    """A nested config's problems, their field names under `prefix`."""
    return [f"{prefix}.{problem}" for problem in problems]


def positive_fields(config, *names: str) -> list[str]:
    """positive() for each named field of `config`."""
    return [p for name in names for p in positive(name, getattr(config, name))]


def non_negative_fields(config, *names: str) -> list[str]:
    """at_least(0) for each named field of `config`."""
    return [
        p for name in names for p in at_least(name, getattr(config, name), 0.0)
    ]


def at_least_fields(config, minimum: float, *names: str) -> list[str]:
    """at_least(minimum) for each named field of `config`."""
    return [
        p for name in names
        for p in at_least(name, getattr(config, name), minimum)
    ]


def within_range(name: str, value: float, low: float, high: float, *,
                 high_included: bool) -> list[str]:
    """[] when value is in (low, high] (`high_included`) or (low, high)."""
    inside = low < value <= high if high_included else low < value < high
    if inside:
        return []
    bounds = f"({low}, {high}{']' if high_included else ')'}"
    return [f"{name}: must be in {bounds}, got {value!r}"]
