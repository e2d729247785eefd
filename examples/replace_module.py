"""Swap one TBAS module for your own: here the contact line solver is
replaced by one that never reports a contact, and the episode runs with
everything else unchanged (identify only, to keep it short).

A replacement is a function (builder, ports) -> system, whose system has
the same input and output port names as the module it replaces.
`ports` holds what the robot has and nothing of the world's truth: its
sensors' output ports (`wrist_wrench`, `tactile_contacts`, `arm_state`),
the other modules' outputs (`hand_state`, `body_schema`), a few settings,
and `scene`, the SceneFacts a robot is told (the screen, the table); see
MODULE_PORTS in tbas_drake/experiments/diagram.py.
"""

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from tbas_drake.core.messages import ContactEstimate
from tbas_drake.experiments.diagram import build_tbas_diagram
from tbas_drake.experiments.scenario import load_scenario


class NeverTouches(LeafSystem):
    """A contact module that feels nothing (it could read the wrist wrench
    from the port it is handed; it does not)."""

    def __init__(self):
        super().__init__()
        self.DeclareAbstractOutputPort(
            "contact", lambda: AbstractValue.Make(ContactEstimate()),
            lambda context, output: output.set_value(ContactEstimate()))


def add_never_touches(builder, ports):
    print("the contact module is handed:", ", ".join(sorted(ports)))
    screen = ports["scene"].screen
    print(f"the screen covers x {screen.x_range}, y {screen.y_range}")
    return builder.AddNamedSystem("never_touches", NeverTouches())


def main():
    scenario = load_scenario()
    handles = build_tbas_diagram(scenario, replace={
        "contact": add_never_touches})
    print("contact module:", handles.systems["contact"].get_name())
    return handles


if __name__ == "__main__":
    main()
