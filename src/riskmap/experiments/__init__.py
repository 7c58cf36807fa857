"""Experiments: the stage above ``sim``, ``data``, ``irl`` and ``eval`` that joins them.

``generate`` (simulated worlds -> dataset splits; ``simulate_split`` is ``riskmap simulate``),
``simlog`` (simulated drives written as bags, for tests and benchmarks of ingestion),
``evaluation`` (``evaluate_method``: ``riskmap evaluate``), ``navigation`` (``navigate_course``:
``riskmap navigate``), ``tables`` (Tables I-III from the files the stages wrote), ``layout``
(``ExperimentLayout``: the folder of an experiment) and ``pipeline`` (``riskmap demo`` and
``riskmap reproduce`` as a list of these calls).
"""
