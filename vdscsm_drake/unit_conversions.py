"""Conversions used at the edges (CLI, plots, CAN frames); everything inside is SI."""

import math

M_TO_MM = 1e3  # millimetres per metre
KG_TO_G = 1e3  # grams per kilogram
G_TO_KG = 1e-3  # kilograms per gram
A_TO_MA = 1e3  # milliamperes per ampere
RAD_PER_S_TO_RPM = 60.0 / (2.0 * math.pi)  # revolutions per minute per radian per second
