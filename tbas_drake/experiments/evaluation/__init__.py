"""Many episodes at once: the evaluation behind `tbas evaluate`.

A plan (plan.py) is tools × target positions × seeds, plus no-target
cases. Each episode runs in a worker (worker.py) of an engine (engines.py:
a local process pool, the workers of a Dask distributed cluster, or this
process), and its record (the episode record of docs/design.md, plus the
episode's spec and the worker's peak memory), scored against ground truth
(tbas_drake.experiments.scoring.outcome), is written atomically to
OUT/episodes/<tool>_<target>_<seed>.json by this process (run.py), so the
workers need no shared file system. A record already there for the same
spec is not run again: an interrupted evaluation resumes where it stopped.
At the end OUT/summary.json, OUT/summary.csv, OUT/summary.md (report.py)
and the plots (plots.py) are written. command.py is `tbas evaluate`'s
command line.

    plan = make_plan(["T", "I"], random_targets_n=4, no_target_cases=1,
                     seeds=2)
    summary = run_evaluation(plan, "out/evaluation", workers=2)

An episode whose function raises is recorded with outcome "error" and its
message, and the evaluation goes on. The evaluation imports pydrake only
inside the worker's episode function, so the parent and the plan are
cheap."""
