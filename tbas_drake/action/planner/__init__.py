"""The retrieval planner (system.RetrievalPlanner): its settings and setup
(config), status and motions' kinds (status), what it knows of the target
(estimates), the task's rules (task_rules), the motions (motions,
retrieval), the baseline (baseline) and `tbas learn`'s pokes (learning)."""
