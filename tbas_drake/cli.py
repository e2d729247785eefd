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

EXIT_BAD_INPUT = 2


class BadInput(Exception):
    """Input the command cannot run with; its message is one line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise BadInput(f"{self.prog}: {message}")


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="tbas", description=(
        "Tool-body assimilation on a simulated planar robot (Drake)."))
    commands = parser.add_subparsers(dest="command", required=True,
                                     parser_class=_Parser)

    def episode_options(p):
        p.add_argument("--scenario", help="scenario YAML (overrides the "
                       "default scenario's values that it names)")
        p.add_argument("--tool", help="a tool name (I, T, F, branch, cloud) "
                       "or a tool YAML file")
        p.add_argument("--seed", type=int, help="random seed (>= 0)")
        p.add_argument("--out", default="out/episode",
                       help="output directory (default: out/episode)")
        p.add_argument("--quiet", action="store_true",
                       help="no progress lines")

    run = commands.add_parser("run", help="one blind-retrieval episode")
    episode_options(run)
    target = run.add_mutually_exclusive_group()
    target.add_argument("--target", nargs=2, type=float, metavar=("X", "Y"),
                        help="target position on the table (m)")
    target.add_argument("--no-target", action="store_true",
                        help="no target under the blinder")
    identify = commands.add_parser(
        "identify", help="swing and assimilation only")
    episode_options(identify)
    identify.add_argument("--empty-hand", action="store_true",
                          help="swing with nothing in the hand")
    return parser


def _prepare_scenario(args):
    from tbas_drake.scenario import load_scenario, validate_scenario
    from tbas_drake.tools import load_tool
    scenario = load_scenario(args.scenario)
    if args.tool is not None:
        scenario.tool = args.tool
    if args.seed is not None:
        scenario.seed = args.seed
    if getattr(args, "no_target", False):
        scenario.target.present = False
    if getattr(args, "target", None) is not None:
        scenario.target.present = True
        scenario.target.position_W = list(args.target)
    validate_scenario(scenario, "command line")
    tool = None if getattr(args, "empty_hand", False) else load_tool(
        scenario.tool)
    return scenario, tool


def _check_output_dir(out: Path):
    if out.exists() and not out.is_dir():
        raise BadInput(f"--out {out}: exists and is not a directory")
    parent = out.resolve().parent
    if not parent.exists():
        raise BadInput(f"--out {out}: parent directory {parent} is missing")


def _run_episode_command(args) -> int:
    from tbas_drake.episode import run_episode, write_json_atomic
    from tbas_drake.figures import contact_sheet

    scenario, tool = _prepare_scenario(args)
    out = Path(args.out)
    _check_output_dir(out)
    say = None if args.quiet else (lambda line: print(line, flush=True))
    if say:
        what = tool.name if tool else "nothing"
        say(f"tbas {args.command}: tool {what}, seed {scenario.seed}")
    result = run_episode(scenario, tool=tool, empty_hand=tool is None,
                         progress=say)
    staging = Path(tempfile.mkdtemp(prefix=".tbas-", dir=out.resolve().parent))
    try:
        write_json_atomic(staging / "episode.json", result.record)
        log = result.log
        if log.frames:
            contact_sheet(log.frames, log.frame_times_s,
                          staging / "camera_contact_sheet.png",
                          title=f"camera, tool {result.record['tool']}")
        out.mkdir(exist_ok=True)
        for item in staging.iterdir():
            item.replace(out / item.name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    if say:
        say(f"outcome: {result.record['outcome']}; wrote {out}/episode.json")
    return 0


def main(argv=None) -> int:
    from tbas_drake.scenario import ScenarioError
    from tbas_drake.tools import ToolFileError
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command in ("run", "identify"):
            return _run_episode_command(args)
    except BadInput as e:
        print(str(e), file=sys.stderr)
        return EXIT_BAD_INPUT
    except (ToolFileError, ScenarioError) as e:
        first = str(e).strip().splitlines()[0] if str(e) else repr(e)
        print(f"tbas: {first}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


if __name__ == "__main__":
    sys.exit(main())
