"""Experiments: the stage above ``sim`` and ``data`` that joins them.

``generate`` (simulated worlds -> dataset splits), ``simlog`` (simulated drives written as bags,
for tests and benchmarks of ingestion), ``pipeline`` (``riskmap demo`` and ``riskmap reproduce``).
"""
