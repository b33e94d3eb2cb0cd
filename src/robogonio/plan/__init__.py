"""Measurement planning: stops, kinematics, schedule, safety, time model, RAPID export."""

from robogonio.plan.kinematics import Kinematics, UnreachableError
from robogonio.plan.planner import (
    Plan,
    check_visits,
    make_plan,
    optimise_centre,
    plan_hemisphere,
    visits_of,
)
from robogonio.plan.safety import SafetyError

__all__ = [
    "Kinematics",
    "Plan",
    "SafetyError",
    "UnreachableError",
    "check_visits",
    "make_plan",
    "optimise_centre",
    "plan_hemisphere",
    "visits_of",
]
