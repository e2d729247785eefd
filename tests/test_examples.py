"""The example scripts run, so they never rot; and a replaced module is
handed the robot's sensors and scene facts, never the world's truth."""

import importlib.util
from pathlib import Path

from pydrake.systems.framework import OutputPort

from tbas_drake.core.camera_model import CameraModel
from tbas_drake.experiments import diagram
from tbas_drake.experiments.scenario import load_scenario
from tbas_drake.experiments.scoring.outcome import target_retrieved
from tbas_drake.sensation.associative_memory import AssociativeMemory
from tbas_drake.sensation.contact.config import ContactLineSolverConfig
from tbas_drake.sensation.visual_haptic_memory import VisualHapticMemoryConfig

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_replace_module_swaps_the_contact_solver(capsys):
    handles = _load("replace_module").main()
    assert handles.systems["contact"].get_name() == "never_touches"
    said = capsys.readouterr().out
    assert "handed: arm_state, body_schema, config, hand_state" in said
    assert "x (-0.35, 0.35), y (0.55, 0.95)" in said


def test_replacements_are_handed_sensors_not_the_truth():
    handed = {}

    def spy(name):
        def build(builder, ports):
            handed[name] = dict(ports)
            return diagram.MODULE_BUILDERS[name](builder, ports)
        return build

    scenario = load_scenario()
    diagram.build_tbas_diagram(
        scenario, replace={"contact": spy("contact"), "memory": spy("memory")})
    for name in ("contact", "memory"):
        assert sorted(handed[name]) == sorted(diagram.MODULE_PORTS[name])
        for key, value in handed[name].items():
            # Ports, numbers, the robot's own models, what it is told and
            # the module's own settings: no World, Scenario, plant, body or
            # tool file.
            assert isinstance(value, (OutputPort, float, int, type(None),
                                      diagram.SceneFacts, CameraModel,
                                      AssociativeMemory,
                                      ContactLineSolverConfig,
                                      VisualHapticMemoryConfig)), (name, key)
    scene = handed["memory"]["scene"]
    assert scene.screen.x_range == tuple(scenario.blinder.x_range)
    assert scene.screen.y_range == tuple(scenario.blinder.y_range)
    assert "target" not in repr(scene) and "tool" not in repr(scene)


def test_custom_tool_is_identified():
    record = _load("custom_tool").main()
    assert record["tool"] == "rake"
    assert record["contingency"]["tool_detected"]
    assert record["body_schema"]["iou_truth"] > 0.75


def test_full_episode_script_retrieves_the_default_target():
    # The default target (0.05, 0.78) lies well within the T's reach.
    status, target_W = _load("full_episode").main(["--tool", "T",
                                                   "--time-limit", "40"])
    assert status.phase == "done"
    assert status.outcome == "retrieved", status.events
    assert status.actions >= 1
    # Ground truth agrees: the target is out from under the screen.
    blinder = load_scenario().blinder
    assert target_retrieved(target_W, blinder.x_range, blinder.y_range)
