"""Studies that reproduce or extend the paper's figures and experiments.

Each study is a function that returns its data, writes a CSV and a PNG, and is reachable
from the CLI; ``analysis.reproduce`` runs them all and writes ``report.md``.
"""
