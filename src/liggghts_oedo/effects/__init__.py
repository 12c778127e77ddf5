"""Physical effects that can be switched on in a case (catalogue in catalogue.py)."""
from .catalogue import CATALOGUE, Effect, Param, packing_relevant  # noqa: F401
