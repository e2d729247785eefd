"""Running one episode headless and turning its log into the episode record
(DESIGN.md, "The episode record")."""

from dataclasses import dataclass
import json
import os
from pathlib import Path
import tempfile
import time

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import (
    ApplySimulatorConfig,
    Simulator,
    SimulatorStatus,
)

from tbas_drake.diagram import TbasDiagram, build_tbas_diagram
from tbas_drake.episode_monitor import EpisodeLog
from tbas_drake.scenario import Scenario
from tbas_drake.tools import ToolSpec, load_tool

_TERMINATED = SimulatorStatus.ReturnReason.kReachedTerminationCondition


@dataclass
class EpisodeResult:
    record: dict
    log: EpisodeLog
    handles: TbasDiagram


def _true_inertia(tool: ToolSpec | None) -> dict | None:
    if tool is None:
        return None
    truth = tool.mass_properties()
    return {"mass_kg": truth.mass_kg, "com_G": truth.com_G[:2].tolist(),
            "izz_com_kgm2": truth.izz_com_kgm2}


def _target_positions(handles: TbasDiagram, log: EpisodeLog):
    body = handles.world.target_body
    if body is None or not log.plant_positions:
        return None, None
    start = body.floating_positions_start()
    # Floating body positions: quaternion (4) then translation (3).
    first = log.plant_positions[0][start + 4:start + 6]
    last = log.plant_positions[-1][start + 4:start + 6]
    return first.tolist(), last.tolist()


def make_record(scenario: Scenario, handles: TbasDiagram, log: EpisodeLog,
                *, outcome: str | None, sim_time_s: float,
                wall_time_s: float, message: str | None = None) -> dict:
    """The episode record. Keys that this build of the pipeline cannot fill
    are null or empty, never invented."""
    tool = handles.world.tool
    initial, final = _target_positions(handles, log)
    record = {
        "tool": tool.name if tool else None,
        "seed": scenario.seed,
        "outcome": outcome,
        "sim_time_s": sim_time_s,
        "wall_time_s": wall_time_s,
        "actions": None,
        "contingency": {"tool_detected": None, "detected_at_s": None,
                        "tool_correlation": None,
                        "max_distractor_correlation": None},
        "body_schema": {"polygon_G": None, "iou_truth": None},
        "inertia": {"estimate": None, "truth": _true_inertia(tool),
                    "rel_error": None},
        "contacts": [],
        "likelihood": [],
        "target": {"initial_W": initial, "final_W": final},
    }
    if message is not None:
        record["message"] = message
    return record


def run_episode(scenario: Scenario, *, tool: ToolSpec | None = None,
                empty_hand: bool = False, progress=None,
                chunk_s: float = 0.5,
                frame_rate_hz: float = 2.0) -> EpisodeResult:
    """Builds the diagram and simulates it to its time bound. A simulation
    that fails ends with outcome "error" and the failure's message."""
    if tool is None and not empty_hand:
        tool = load_tool(scenario.tool)
    handles = build_tbas_diagram(scenario, tool, empty_hand=empty_hand,
                                 frame_rate_hz=frame_rate_hz)
    simulator = Simulator(handles.diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    context = simulator.get_mutable_context()
    handles.diagram.SetRandomContext(context, RandomGenerator(scenario.seed))
    plant = handles.world.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    wall_start = time.perf_counter()
    outcome, message = None, None
    end = handles.end_time_s
    try:
        simulator.Initialize()
        while context.get_time() < end - 1e-9:
            target = min(end, context.get_time() + chunk_s)
            status = simulator.AdvanceTo(target)
            if progress is not None:
                progress(f"t = {context.get_time():5.2f} s  "
                         f"phase = {_phase_name(handles, context)}")
            if status.reason() == _TERMINATED:
                break
        if not np.all(np.isfinite(plant.GetPositions(plant_context))):
            raise RuntimeError("the simulation diverged (non-finite state)")
    except RuntimeError as e:
        outcome, message = "error", str(e).strip().splitlines()[0]
    wall = time.perf_counter() - wall_start
    log = handles.monitor.log(handles.monitor.GetMyContextFromRoot(context))
    record = make_record(scenario, handles, log, outcome=outcome,
                         sim_time_s=float(context.get_time()),
                         wall_time_s=wall, message=message)
    return EpisodeResult(record=record, log=log, handles=handles)


def _phase_name(handles: TbasDiagram, context) -> str:
    t = context.get_time()
    if t < handles.swing.rest_s:
        return "rest"
    return "swing" if t < handles.swing.end_s else "hold"


def write_json_atomic(path: Path, data: dict):
    """Writes `data` as JSON to `path` through a temporary file and a
    rename, so a reader never sees half a file."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=2, default=_json_default)
            f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot write {type(value).__name__} to JSON")
