"""Copying the solver's value dataclasses cheaply (they run at the sensor
rate)."""


def copy_with(obj, **changes):
    """dataclasses.replace for plain dataclasses (no __post_init__, no
    init=False fields), without re-running __init__: a shallow copy."""
    new = object.__new__(type(obj))
    new.__dict__.update(obj.__dict__)
    new.__dict__.update(changes)
    return new
