"""Benchmarks: ``psychotact bench NAME``. One module per benchmark, found by discovery.

Each module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args, ctx) -> int``. A benchmark measures its baseline in the same run and
prints ratios against it; with ``--json`` it prints one JSON object instead.
"""
