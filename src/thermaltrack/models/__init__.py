"""Updraft models: pure functions of position (and height).

Wharington and Gedeon are the filter's measurement models (eq. 2.3, 2.4); Allen (2006)
and the ``ThermalField`` simulate the atmosphere for closed-loop runs.
"""
from .filter_models import (  # noqa: F401
    FILTER_MODELS,
    FilterModel,
    gedeon,
    get_filter_model,
    wharington,
)
