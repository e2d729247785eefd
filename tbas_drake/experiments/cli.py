"""The `tbas` command: run, identify, learn, evaluate.

Bad input ends with one line on stderr naming the problem and exit code 2,
and nothing is written to the output directory: every output is first
written to a temporary directory beside it and moved into place at the end.
"""

import argparse
from pathlib import Path
import shutil
import sys
import tempfile

from tbas_drake.core.paths import MODELS_DIR
from tbas_drake.experiments.bad_input import (
    EXIT_BAD_INPUT,
    BadInput,
    check_output_dir,
    check_output_file,
)

# `tbas learn --pokes`: the memory's fit needs three pokes with an
# impulse; more than MAX_POKES would only make the session long.
MIN_POKES = 3
MAX_POKES = 100
DEFAULT_POKES = 16
# Camera frames per second with the video, and without (enough for the
# contact sheet and the contingency plot).
VIDEO_FRAME_RATE_HZ = 5.0
FRAME_RATE_HZ = 2.0
LEARN_SCENARIO = MODELS_DIR / "scenarios" / "learn.yaml"


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise BadInput(f"{self.prog}: {message}")


def _episode_options(p):
    """The options that `tbas run` and `tbas identify` share."""
    p.add_argument("--scenario", help="scenario YAML (overrides the "
                   "default scenario's values that it names)")
    p.add_argument("--tool", help="a tool name (I, T, F, branch, cloud) "
                   "or a tool YAML file")
    p.add_argument("--seed", type=int, help="random seed (>= 0)")
    p.add_argument("--out", default="out/episode",
                   help="output directory (default: out/episode)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress lines")


def _add_run_command(commands):
    run = commands.add_parser("run", help="one blind-retrieval episode")
    _episode_options(run)
    run.add_argument("--memory", help="associative memory file (default: "
                     "models/memory/default_memory.json, made by tbas learn)")
    run.add_argument("--memory-out", metavar="FILE",
                     help="save the associative memory as the episode "
                     "left it (what it learned while it acted), for the "
                     "next episode's --memory")
    run.add_argument("--baseline", action="store_true",
                     help="no contact localisation or memory: the innate "
                     "sweep alone")
    run.add_argument("--no-video", action="store_true",
                     help="skip the camera video")
    run.add_argument("--rack", nargs="+", metavar="TOOL",
                     help="tools (names or files) lying on the table in "
                     "the default layout; the hand starts empty and the "
                     "robot takes the one whose shape can do the job")
    run.add_argument("--holding", metavar="TOOL",
                     help="with --rack: this one of the rack's tools starts "
                     "in the hand (the robot may put it down and take "
                     "another)")
    run.add_argument("--replay", action="store_true",
                     help="also write replay.html: the episode in 3-D, a "
                     "Meshcat recording that a browser plays offline")
    target = run.add_mutually_exclusive_group()
    target.add_argument("--target", nargs=2, type=float, metavar=("X", "Y"),
                        help="target position on the table (m)")
    target.add_argument("--no-target", action="store_true",
                        help="no target under the blinder")


def _add_identify_command(commands):
    identify = commands.add_parser(
        "identify", help="swing and assimilation only")
    _episode_options(identify)
    identify.add_argument("--empty-hand", action="store_true",
                          help="swing with nothing in the hand")


def _add_learn_command(commands):
    learn = commands.add_parser(
        "learn", help="learn the visual-haptic associative memory by poking "
        "a visible target")
    learn.add_argument("--scenario", default=str(LEARN_SCENARIO),
                       help="scenario YAML (default: models/scenarios/"
                       "learn.yaml, the blinder away)")
    learn.add_argument("--tool", help="the tool to poke with")
    learn.add_argument("--seed", type=int, help="random seed (>= 0)")
    learn.add_argument("--pokes", type=int, default=DEFAULT_POKES,
                       help=f"number of pokes (default {DEFAULT_POKES})")
    learn.add_argument("--out", default="out/memory.json",
                       help="memory file to write (default out/memory.json)")
    learn.add_argument("--quiet", action="store_true")


def _build_parser() -> argparse.ArgumentParser:
    from tbas_drake.experiments.evaluation.command import add_evaluate_command

    parser = _Parser(prog="tbas", description=(
        "Tool-body assimilation on a simulated planar robot (Drake)."))
    commands = parser.add_subparsers(dest="command", required=True,
                                     parser_class=_Parser)
    _add_run_command(commands)
    _add_identify_command(commands)
    _add_learn_command(commands)
    add_evaluate_command(commands)
    return parser


def _prepare_scenario(args):
    """The scenario the command line asks for, validated, and the tool in
    the hand (None with --empty-hand, or a scenario whose hand starts
    empty: `tool: null`)."""
    from tbas_drake.experiments.payload import load_carryable_tool
    from tbas_drake.experiments.scenario import load_scenario, validate_scenario
    scenario = load_scenario(args.scenario)
    if args.tool is not None:
        scenario.tool = args.tool
    if getattr(args, "rack", None):
        if args.tool is not None:
            raise BadInput("tbas run: --rack starts with an empty hand; "
                           "not with --tool")
        scenario.rack = rack_for(scenario, args.rack,
                                 getattr(args, "holding", None))
        scenario.tool = None
    elif getattr(args, "holding", None):
        raise BadInput("tbas run: --holding names one of the --rack's tools")
    if args.seed is not None:
        scenario.seed = args.seed
    if getattr(args, "no_target", False):
        scenario.target.present = False
    if getattr(args, "target", None) is not None:
        scenario.target.present = True
        scenario.target.position_W = list(args.target)
    validate_scenario(scenario, "command line")
    if args.command != "run" and scenario.rack_in_hand() is not None:
        raise BadInput(f"tbas {args.command}: a rack object in the hand at "
                       "start (in_hand) is for tbas run")
    empty = getattr(args, "empty_hand", False) or scenario.tool is None
    if args.command == "run" and empty and not scenario.rack:
        raise BadInput("tbas run: the hand is empty and no object lies on "
                       "the table: give a --tool or a --rack")
    if args.command == "learn" and empty:
        raise BadInput("tbas learn: the hand is empty: give a --tool")
    tool = None if empty else load_carryable_tool(scenario.tool)
    return scenario, tool


def _hand_at_start(scenario, tool) -> str:
    """What the hand holds at start and what lies on the table, for the
    progress line."""
    rack = [e.tool for e in scenario.rack if not e.in_hand]
    lying = f", on the table {' '.join(rack)}" if rack else ""
    held = tool.name if tool is not None else scenario.holding
    return f"tool {held or 'nothing'}{lying}"


def rack_for(scenario, names, holding: str | None = None) -> list:
    """The rack of `names` in the default layout, the distractor moved out
    of its way (rack_layout.RACK_DISTRACTOR_CENTER_W); `holding` (one of
    `names`) starts in the hand, the others lie on the table."""
    from tbas_drake.experiments.rack_layout import (
        RACK_DISTRACTOR_CENTER_W,
        RackLayoutError,
        default_rack_layout,
    )
    from tbas_drake.world.scenario import RackItem

    if holding is not None and holding not in names:
        raise BadInput(f"tbas run: --holding {holding}: not one of the "
                       f"--rack's tools ({' '.join(names)})")
    scenario.distractor.center_W = list(RACK_DISTRACTOR_CENTER_W)
    lying = [name for name in names if name != holding]
    try:
        layout = default_rack_layout(lying, scenario)
    except (RackLayoutError, ValueError) as e:
        raise BadInput(f"tbas run: --rack: {e}") from None
    rack = [RackItem(tool=name, pose_W=pose) for name, pose in layout]
    if holding is not None:
        rack.append(RackItem(tool=holding, in_hand=True))
    return rack


def _staged(out: Path):
    """A temporary directory beside `out`; its files move into `out` only
    when the command succeeds."""
    out.resolve().parent.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(prefix=".tbas-", dir=out.resolve().parent))


def _publish(staging: Path, out: Path):
    out.mkdir(exist_ok=True)
    for item in staging.iterdir():
        item.replace(out / item.name)


def _memory_out(args) -> Path | None:
    """`tbas run --memory-out FILE`, checked before the episode: a
    writable file, and a memory system to save (not with --baseline)."""
    if getattr(args, "memory_out", None) is None:
        return None
    if args.baseline:
        raise BadInput("tbas run: --memory-out: the baseline has no memory "
                       "system to save (leave out --baseline)")
    path = Path(args.memory_out)
    try:
        check_output_file(path)
    except BadInput as e:
        # check_output_file names the path as --out's.
        raise BadInput(f"tbas run: --memory-out"
                       f"{str(e).removeprefix('--out')}") from None
    return path


def _save_learned_memory(result, path: Path, say) -> int:
    """Writes the memory the episode ended with to `path` (atomically):
    0, or 1 with one line on stderr when the episode left none to save
    (it failed, or its memory module does not learn)."""
    from tbas_drake.sensation.associative_memory import save_memory

    if result.record["outcome"] == "error":
        print(f"tbas run: the episode failed; {path} not written",
              file=sys.stderr)
        return 1
    memory = result.learned_memory()
    if memory is None:
        print(f"tbas run: the memory module does not learn; {path} not "
              "written", file=sys.stderr)
        return 1
    save_memory(memory, path)
    if say:
        say(f"memory after the episode: {memory.num_pokes} pokes; wrote "
            f"{path}")
    return 0


def _run_episode_command(args) -> int:
    from tbas_drake.core.paths import DEFAULT_MEMORY
    from tbas_drake.experiments.episode import run_episode
    from tbas_drake.experiments.files import write_json_atomic
    from tbas_drake.sensation.associative_memory import load_memory

    scenario, tool = _prepare_scenario(args)
    out = Path(args.out)
    check_output_dir(out)
    memory_out = _memory_out(args)
    memory = None
    baseline = getattr(args, "baseline", False)
    if args.command == "run":
        memory = load_memory(args.memory or DEFAULT_MEMORY)
    say = None if args.quiet else (lambda line: print(line, flush=True))
    if say:
        say(f"tbas {args.command}: {_hand_at_start(scenario, tool)}, "
            f"seed {scenario.seed}, "
            f"time bound {scenario.time_limit_s:.0f} s")
    video = args.command == "run" and not getattr(args, "no_video", False)
    frame_rate = VIDEO_FRAME_RATE_HZ if video else FRAME_RATE_HZ
    replay = None
    if getattr(args, "replay", False):
        from tbas_drake.experiments.replay import EpisodeReplay
        replay = EpisodeReplay()
    result = run_episode(scenario, tool=tool, empty_hand=tool is None,
                         mode=args.command, memory=memory,
                         use_localization=not baseline, progress=say,
                         frame_rate_hz=frame_rate,
                         observers=None if replay is None
                         else replay.add_to_diagram)
    staging = _staged(out)
    try:
        write_json_atomic(staging / "episode.json", result.record)
        if replay is not None:
            replay.write_html(result, staging / "replay.html")
        _write_figures(result, scenario, staging, args.command, video,
                       frame_rate)
        _publish(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    if say:
        record = result.record
        what = (f"outcome: {record['outcome']} after {record['actions']} "
                "actions" if args.command == "run" else "identified")
        say(f"{what}, {record['sim_time_s']:.1f} s simulated in "
            f"{record['wall_time_s']:.1f} s; wrote {out}/")
    if memory_out is not None:
        return _save_learned_memory(result, memory_out, say)
    return 0


def _write_figures(result, scenario, staging: Path, command: str,
                   video: bool, frame_rate: float):
    from tbas_drake.experiments import figures
    from tbas_drake.experiments.figure_data import episode_figure_data
    from tbas_drake.experiments.figures_likelihood import (
        likelihood_grid_figure,
    )
    from tbas_drake.experiments.figures_paths import tool_paths_figure
    from tbas_drake.experiments.figures_perception import (
        contingency_cases_figure,
    )

    log, record = result.log, result.record
    if log.frames:
        figures.contact_sheet(log.frames, log.frame_times_s,
                              staging / "camera_contact_sheet.png",
                              title=f"camera, tool {record['tool']}")
    data = episode_figure_data(result, scenario)
    if data.contingency:
        contingency_cases_figure([(f"tool {record['tool']}", data)],
                                 staging / "fig6_contingency.png")
    if command == "run":
        tool_paths_figure(data, staging / "fig7_tool_paths.png")
        if data.likelihood_moments:
            likelihood_grid_figure([data], staging / "fig8_likelihood.png")
        if record.get("tools"):
            from tbas_drake.experiments.figure_data import screen_of
            from tbas_drake.experiments.figures_rack import rack_figure

            # The last choice that took an object (a handed one is none).
            choices = [t["choice"] for t in record["tools"] if t["choice"]]
            taken = [c for c in choices if c["chosen"] is not None]
            if choices:
                rack_figure((taken or choices)[-1], screen_of(scenario),
                            staging / "rack_choice.png")
        if video:
            figures.camera_video(log.frames, log.frame_times_s,
                                 staging / "camera.mp4", fps=frame_rate)


def _learn_command(args) -> int:
    from tbas_drake.experiments.episode import learn_from_episode, run_episode
    from tbas_drake.sensation.associative_memory import (
        MemoryFitError,
        save_memory,
    )

    if not MIN_POKES <= args.pokes <= MAX_POKES:
        raise BadInput(f"tbas learn: --pokes {args.pokes}: need {MIN_POKES} "
                       f"to {MAX_POKES} pokes")
    scenario, tool = _prepare_scenario(args)
    out = Path(args.out)
    check_output_file(out)
    say = None if args.quiet else (lambda line: print(line, flush=True))
    if say:
        say(f"tbas learn: tool {tool.name}, {args.pokes} pokes")
    result = run_episode(scenario, tool=tool, mode="learn",
                         learn_pokes=args.pokes, progress=say)
    if result.record["outcome"] == "error":
        print("tbas learn: the simulation failed: "
              f"{result.record.get('message')}", file=sys.stderr)
        return 1
    try:
        memory = learn_from_episode(result)
    except MemoryFitError as e:
        # The run itself worked: not bad input, but no memory either.
        print(f"tbas learn: cannot fit the memory: {e} (of {args.pokes} "
              f"pokes); {out} not written", file=sys.stderr)
        return 1
    save_memory(memory, out)
    if say:
        say(f"memory: s = {memory.a_m_per_N2s2:.3f}·J² m from "
            f"{memory.num_pokes} pokes (R² {memory.r_squared:.2f}); "
            f"wrote {out}")
    return 0


def main(argv=None) -> int:
    from tbas_drake.sensation.associative_memory import MemoryFileError
    from tbas_drake.world.scenario import ScenarioError
    from tbas_drake.world.tools import ToolFileError
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command in ("run", "identify"):
            return _run_episode_command(args)
        if args.command == "learn":
            return _learn_command(args)
        if args.command == "evaluate":
            from tbas_drake.experiments.evaluation.command import (
                evaluate_command,
            )
            return evaluate_command(args)
    except BadInput as e:
        print(str(e), file=sys.stderr)
        return EXIT_BAD_INPUT
    except (ToolFileError, ScenarioError, MemoryFileError) as e:
        first = str(e).strip().splitlines()[0] if str(e) else repr(e)
        print(f"tbas: {first}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


if __name__ == "__main__":
    sys.exit(main())
