"""What the hand holds changes when it closes on an object or lets one go:
each change starts a new epoch of the body representation. The planner's
`hand_epoch` output, [k, swing_start_s, swing_end_s], says which (k = 0:
the hand as the episode started; the modules' own settings give its swing)
and when the swing that shows the new hand runs (NaN while none is
scheduled). On a new epoch the modules that learn the tool (the
contingency, the inertia estimator, the body schema) forget the old one
and learn again over the new swing."""

from dataclasses import dataclass
import math

HAND_EPOCH_SIZE = 3


@dataclass(frozen=True)
class HandEpoch:
    index: int = 0
    swing_start_s: float = math.nan
    swing_end_s: float = math.nan

    @staticmethod
    def of(value) -> "HandEpoch":
        return HandEpoch(int(round(float(value[0]))), float(value[1]),
                         float(value[2]))

    def vector(self) -> list[float]:
        return [float(self.index), self.swing_start_s, self.swing_end_s]


def read_epoch(port, context) -> HandEpoch:
    """The epoch on an optional `hand_epoch` input (unconnected: 0)."""
    if not port.HasValue(context):
        return HandEpoch()
    return HandEpoch.of(port.Eval(context))


__all__ = ["HAND_EPOCH_SIZE", "HandEpoch", "read_epoch"]
