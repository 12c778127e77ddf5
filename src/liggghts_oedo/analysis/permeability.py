"""Kozeny-Carman permeability from void ratio and the PSD's specific surface."""
from __future__ import annotations

import numpy as np


def void_ratio(porosity):
    n = np.asarray(porosity, float)
    return n / (1.0 - n)


def porosity_from_void_ratio(e):
    e = np.asarray(e, float)
    return e / (1.0 + e)


def kozeny_carman(void_ratio_, specific_surface, C=5.0):
    """K = (1/C) (1/S0^2) e^3/(1+e), in m^2 (S0 in m^-1: solid surface per solid volume)."""
    e = np.asarray(void_ratio_, float)
    return (1.0 / C) / specific_surface ** 2 * e ** 3 / (1.0 + e)
