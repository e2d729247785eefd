"""`tbas evaluate`'s tables of what the robot did: the action mix per tool
and the time from the first felt contact to the retrieval, on hand-made
records, against counts and times worked out by hand."""

import csv
import io
import json

import pytest

from tbas_drake.action.planner.status import ActionKind
from tbas_drake.experiments.evaluation.actions import ACTION_KINDS
from tbas_drake.experiments.evaluation.plan import make_plan
from tbas_drake.experiments.evaluation.report import (
    CSV_COLUMNS,
    format_action_table,
    summary_csv,
    summary_markdown,
)
from tbas_drake.experiments.evaluation.run import run_evaluation
from tbas_drake.experiments.evaluation.summary import summarise


def _action(kind, onset=None, contacts=None):
    return {"kind": kind, "t_onset_s": onset,
            "contacts": contacts if contacts is not None
            else (0 if onset is None else 1)}


def _record(tool, outcome, log, *, contacts=(), retrieved_at=None,
            sim=40.0):
    events = [{"t_s": 5.6, "event": "phase search"}]
    if retrieved_at is not None:
        events.append({"t_s": retrieved_at,
                       "event": "outcome retrieved: target seen"})
    record = {"tool": tool, "outcome": outcome, "sim_time_s": sim,
              "contacts": [{"t_s": t, "false_contact": False}
                           for t in contacts],
              "events": events, "spec": {"tool_label": tool}}
    if log is not None:
        record["action_log"] = log
    return record


RECORDS = [
    # A: first contact 9.35 (the log's onset, before the solver's 9.40);
    # retrieved at 17.95: 8.6 s.
    _record("A", "retrieved",
            [_action("sweep", 9.35), _action("retrieve", 10.2)],
            contacts=[9.40, 10.25], retrieved_at=17.95),
    # The solver's contact (11.9) before the log's first onset (12.0);
    # retrieved at 30.1: 18.2 s.
    _record("A", "retrieved",
            [_action("sweep"), _action("strike", 12.0),
             _action("retrieve"), _action("look")],
            contacts=[11.9], retrieved_at=30.1),
    # Not retrieved: in the mix, not in the times.
    _record("A", "not_found",
            [_action("sweep"), _action("sweep", 20.0), _action("drag")],
            contacts=[20.05]),
    # Retrieved with no felt contact (the baseline: no memory, no solver).
    _record("A", "retrieved",
            [_action("retrieve", contacts=None),
             _action("retrieve", contacts=None)], retrieved_at=50.0),
    # B: an error record without a log.
    _record("B", "error", None),
    # Retrieved, no events: the retrieval at sim_time_s, 15 - 7 = 8 s.
    {**_record("B", "retrieved", [_action("retrieve", 7.0)], sim=15.0),
     "events": []},
]


def test_the_tables_kinds_are_the_planners():
    assert sorted(ACTION_KINDS) == sorted(kind.value for kind in ActionKind)


def test_action_mix_per_tool_by_hand():
    summary = summarise(RECORDS)
    a, b = summary["per_tool"]["A"], summary["per_tool"]["B"]
    assert a["action_mix"]["counts"] == {
        "sweep": 4, "strike": 1, "retrieve": 4, "drag": 1, "look": 1}
    assert a["action_mix"]["actions"] == 11
    assert a["action_mix"]["episodes"] == 4
    assert a["action_mix"]["shares"]["sweep"] == pytest.approx(4 / 11)
    assert a["action_mix"]["shares"]["drag"] == pytest.approx(1 / 11)
    # The error record has no log: B's mix is its one retrieve.
    assert b["action_mix"]["episodes"] == 1
    assert b["action_mix"]["shares"] == {
        "sweep": 0.0, "strike": 0.0, "retrieve": 1.0, "drag": 0.0,
        "look": 0.0}
    assert summary["action_mix"]["counts"]["retrieve"] == 5
    assert summary["action_mix"]["actions"] == 12
    empty = summarise([_record("C", "error", None)])["action_mix"]
    assert empty["actions"] == 0 and empty["shares"]["sweep"] is None


def test_first_contact_to_retrieval_per_tool_by_hand():
    summary = summarise(RECORDS)
    a = summary["per_tool"]["A"]["contact_to_retrieval_s"]
    assert a["episodes"] == 2 and a["without_contact"] == 1
    assert a["median_s"] == pytest.approx((8.6 + 18.2) / 2)
    assert a["min_s"] == pytest.approx(8.6)
    assert a["max_s"] == pytest.approx(18.2)
    b = summary["per_tool"]["B"]["contact_to_retrieval_s"]
    assert b["episodes"] == 1 and b["without_contact"] == 0
    assert b["median_s"] == pytest.approx(8.0)
    overall = summary["contact_to_retrieval_s"]
    assert overall["median_s"] == pytest.approx(8.6)
    assert (overall["min_s"], overall["episodes"]) == (pytest.approx(8.0), 3)
    assert overall["without_contact"] == 1


def test_the_markdown_table_and_the_csv_columns():
    summary = summarise(RECORDS)
    table = format_action_table(summary)
    lines = table.splitlines()
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    assert header[:7] == ["tool", "actions", *ACTION_KINDS]
    rows = {line.split("|")[1].strip(): [c.strip() for c in
                                         line.strip("|").split("|")]
            for line in lines[2:]}
    assert rows["A"] == ["A", "11", "4 (36%)", "1 (9%)", "4 (36%)",
                         "1 (9%)", "1 (9%)", "13.4 (8.6-18.2)", "8.6–18.2",
                         "2", "1"]
    # Of two values the bootstrap's medians are either, or their mean; of
    # one, only it.
    assert rows["B"][7:] == ["8.0 (8.0-8.0)", "8.0–8.0", "1", "0"]
    assert rows["all"][1] == "12"
    markdown = summary_markdown({**summary, "machine": {}, "throughput": {},
                                 "date": "today"})
    assert table in markdown
    # The older columns stay first, in their order.
    assert CSV_COLUMNS[-7:] == ("sweep_actions", "strike_actions",
                                "retrieve_actions", "drag_actions",
                                "look_actions", "first_contact_s",
                                "contact_to_retrieval_s")
    csv_rows = list(csv.DictReader(io.StringIO(summary_csv(RECORDS))))
    assert csv_rows[1]["strike_actions"] == "1"
    assert csv_rows[1]["look_actions"] == "1"
    assert float(csv_rows[1]["first_contact_s"]) == 11.9
    assert float(csv_rows[1]["contact_to_retrieval_s"]) == pytest.approx(18.2)
    assert csv_rows[2]["contact_to_retrieval_s"] == ""  # not retrieved
    assert csv_rows[4]["sweep_actions"] == ""  # no log


def hand_made_episode(spec):
    """RECORDS[seed], as an episode function (module level: importable)."""
    return RECORDS[spec.seed]


def test_the_files_of_an_evaluation_hold_the_tables(tmp_path):
    plan = make_plan(["T"], targets=[(0.0, 0.7)], seeds=2,
                     no_target_cases=0)
    summary = run_evaluation(plan, tmp_path, engine="inline",
                             episode_fn=hand_made_episode, progress=False,
                             plots=False, reaches={"T": 0.96})
    written = json.loads((tmp_path / "summary.json").read_text())
    # The first two records: 2 sweeps, 1 strike, 2 retrieves, 1 look.
    assert written["per_tool"]["T"]["action_mix"]["counts"] == {
        "sweep": 2, "strike": 1, "retrieve": 2, "drag": 0, "look": 1}
    assert written["contact_to_retrieval_s"]["episodes"] == 2
    assert written["action_mix"] == summary["action_mix"]
    assert format_action_table(summary) in (
        tmp_path / "summary.md").read_text()
