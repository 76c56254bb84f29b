"""Scoring the tracker: TAP-Vid and BADJA metrics, the data sets and their readers, the
chained-flow baseline, and the evaluation loop behind ``ompp eval``."""
