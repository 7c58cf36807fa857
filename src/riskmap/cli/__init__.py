"""The `riskmap` command: ``main`` parses and dispatches; one module per command group.

``main`` (the parser and dispatch), ``commands`` (simulate, dataset stats, train, report, demo),
``evaluate`` (evaluate, table), ``navigate`` (navigate, nav-table), ``ingest`` (ingest, map,
costmap export). Subcommands import their heavy dependencies only when they run.
"""

from riskmap.cli.main import build_parser, main

__all__ = ["build_parser", "main"]
