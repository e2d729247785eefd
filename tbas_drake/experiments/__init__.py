"""Running and scoring episodes: the Diagram, the episode and its
monitor, scoring against ground truth, the evaluation, figures and the
`tbas` command."""
