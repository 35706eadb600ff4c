"""Conversions used at the edges (CLI, plots); everything inside is SI."""

M_TO_MM = 1e3  # millimetres per metre
