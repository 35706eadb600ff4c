"""Benchmarks of the project: ``python -m benchmarks run [--quick] [--out FILE.json]``.

Each module exports ``run(*, quick: bool) -> list[dict]``; every dict is one figure with
its name, unit, median and spread over repeated runs, and, where an issue sets one, the
target it is measured against. Timings are never asserted in tests.
"""
