"""The planner's error hierarchy.

Every error the planner raises on bad input is a :class:`PlannerError`; those caused by a bad
argument are also :class:`ValueError` so that generic callers can catch them. Messages name the
argument (or task and field) and say what was expected and what arrived.
"""

from __future__ import annotations


class PlannerError(Exception):
    """Base class of every error raised by :mod:`planner`."""


class ParameterError(PlannerError, ValueError):
    """An argument or parameter is outside its valid domain (names the argument)."""


class OutOfTableError(PlannerError, ValueError):
    """A query falls outside the ΔSOC table's grid; the table never extrapolates."""


class InfeasibleError(PlannerError, ValueError):
    """The vehicle cannot fly or drive what was asked (thrust, rotor speed or power limit)."""


class ConfigMismatchError(PlannerError, ValueError):
    """A stored artefact (table, cell file) was built for another model configuration."""


class InfeasibleScheduleError(PlannerError):
    """No schedule satisfies the constraints (e.g. a single task exceeds a full battery)."""
