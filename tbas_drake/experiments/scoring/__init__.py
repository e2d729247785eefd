"""Scoring against ground truth, in one place: what the EpisodeMonitor,
the records, the evaluation and the benchmarks judge the TBAS modules by;
the modules themselves never import it.

assimilation: the swing's tool detection and the learned polygon;
contacts: felt contacts against Drake's tool–target contacts;
pull_reach: the brute-force oracle of how far a tool's true outline pulls;
outcome: an evaluation episode's expected outcome and success."""
