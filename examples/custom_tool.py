"""Hand the robot a tool it has never seen: write a tool file, load it, and
identify it (swing and assimilation only).

    .venv/bin/python examples/custom_tool.py
"""

from pathlib import Path
import tempfile

from tbas_drake.experiments.episode import run_episode
from tbas_drake.experiments.scenario import load_scenario
from tbas_drake.world.tools import load_tool

RAKE = """\
name: rake
color: [0.20, 0.75, 0.85]
thickness: 0.02
density: 600.0
parts:
  - [[0.00, -0.012], [0.30, -0.012], [0.30, 0.012], [0.00, 0.012]]
  - [[0.28, -0.09], [0.31, -0.09], [0.31, 0.09], [0.28, 0.09]]
  - [[0.22, 0.06], [0.28, 0.06], [0.28, 0.09], [0.22, 0.09]]
"""


def main():
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "rake.yaml"
        path.write_text(RAKE)
        tool = load_tool(str(path))
        result = run_episode(load_scenario(), tool=tool, mode="identify")
    record = result.record
    print(f"{tool.name}: detected {record['contingency']['tool_detected']}, "
          f"IoU {record['body_schema']['iou_truth']:.2f}, "
          f"mass error {100 * record['inertia']['rel_error']['mass']:.2f} %")
    return record


if __name__ == "__main__":
    main()
