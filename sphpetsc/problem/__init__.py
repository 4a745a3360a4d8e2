"""The discretised problem: a scene on distributed particles as terms (eqs. 29, 57, 72)."""

from .problem import SeepageProblem
from .state import Retention, State

__all__ = ["SeepageProblem", "State", "Retention"]
