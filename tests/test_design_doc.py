"""docs/design.md against the code: its port table against the Diagram's
own systems and port names (the record's keys are checked against a real
episode in test_cli.py)."""

from pathlib import Path
import re

from tbas_drake.experiments.diagram import build_tbas_diagram
from tbas_drake.experiments.scenario import load_scenario

DESIGN = Path(__file__).resolve().parent.parent / "docs" / "design.md"


def _section(title: str) -> str:
    text = DESIGN.read_text()
    start = text.index(f"## {title}\n")
    end = text.find("\n## ", start + 1)
    return text[start:end if end >= 0 else None]


def design_port_table() -> dict[str, tuple[list[str], list[str]]]:
    """system name -> (input ports, output ports), from the table."""
    table = {}
    for line in _section("Systems and ports").splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 3 or not cells[0].startswith("`"):
            continue
        name = cells[0].strip("`")
        table[name] = (re.findall(r"`([^`]+)`", cells[1]),
                       re.findall(r"`([^`]+)`", cells[2]))
    return table


def design_record_keys() -> set[str]:
    """The top-level keys of episode.json that the design names: the
    backticked names before each bullet's first colon."""
    keys, bullet = set(), None
    section = _section("The episode record")
    for line in section[:section.index("`tbas evaluate` adds")].splitlines():
        if line.startswith("- "):
            bullet = line[2:]
            keys |= set(re.findall(r"`([^`]+)`", bullet.split(":")[0]))
    return keys


def test_the_design_names_every_system_and_port_of_the_diagram():
    handles = build_tbas_diagram(load_scenario())
    table = design_port_table()
    systems = list(handles.systems.values()) + [handles.monitor]
    assert sorted(table) == sorted(s.get_name() for s in systems)
    for system in systems:
        inputs = [system.get_input_port(i).get_name()
                  for i in range(system.num_input_ports())]
        outputs = [system.get_output_port(i).get_name()
                   for i in range(system.num_output_ports())]
        assert table[system.get_name()] == (inputs, outputs), (
            system.get_name())
