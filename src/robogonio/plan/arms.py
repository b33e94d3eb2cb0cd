"""The one place an arm's kinematics is built: ``kinematics_for(cfg.robot)``.

``[robot] model`` names an arm of ``robogonio.arms.ARM_MODELS``; its family
(``KINEMATICS_FAMILIES``) builds its ``Kinematics`` (``robogonio.plan.kinematics``). The
planner, the safety check, the motion model, the centre search, the drivers and the twin
all take it from here.

Families: ``opw`` (``OPWKinematics``: the ABB IRB 1600, its OPW parameters the rig's
``[robot]`` keys) and ``ur`` (``URKinematics``: Universal Robots e-Series, their DH
parameters the maker's). A new family is one module with a ``Kinematics`` and one
``register_family``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

from robogonio.arms import ARM_MODELS, ArmModel, arm_model, register_arm
from robogonio.registry import Registry

__all__ = [
    "ARM_MODELS",
    "KINEMATICS_FAMILIES",
    "ArmModel",
    "KinematicsFamily",
    "arm_model",
    "config_for_arm",
    "kinematics_for",
    "register_arm",
    "register_family",
    "robot_config_for",
]


@dataclass(frozen=True)
class KinematicsFamily:
    """A solver family: ``build(robot: RobotConfig, arm: ArmModel, overrides) ->
    Kinematics`` and a line of ``doc``.
    """

    name: str
    build: Callable
    doc: str


#: The kinematics families, by name.
KINEMATICS_FAMILIES: Registry = Registry("kinematics family")


def register_family(family: KinematicsFamily) -> KinematicsFamily:
    """Add a kinematics family; returns it."""
    return KINEMATICS_FAMILIES.register(family)


def kinematics_for(robot, overrides: dict | None = None):
    """The ``Kinematics`` of a ``[robot]`` section (``overrides``: other kinematic
    parameters of its family, the twin's perturbed arm).
    """
    arm = arm_model(robot.model)
    return KINEMATICS_FAMILIES.lookup(arm.family).build(robot, arm, overrides)


def robot_config_for(name: str):
    """The ``[robot]`` section of an arm from the maker's data."""
    from robogonio.config import RobotConfig

    arm = arm_model(name)
    return RobotConfig(**{**arm.robot, "model": arm.name})


def config_for_arm(cfg, name: str):
    """A rig with the arm ``name`` in place of its own: the ``[robot]`` section from the
    maker's data, the hemisphere's centre the arm's, and ``[hardware] robot`` its driver.
    """
    arm = arm_model(name)
    hemi = cfg.hemisphere
    if arm.centre_mm is not None:
        hemi = dataclasses.replace(hemi, centre_mm=tuple(arm.centre_mm))
    hw = dataclasses.replace(cfg.hardware, robot=arm.driver)
    return cfg.replace(robot=robot_config_for(name), hemisphere=hemi, hardware=hw)


def _opw(robot, arm, overrides):
    from robogonio.plan.kinematics import OPWKinematics

    return OPWKinematics(robot, overrides)


def _ur(robot, arm, overrides):
    from robogonio.plan.ur_kinematics import URKinematics

    try:
        import ur_analytic_ik
    except ImportError:
        raise ValueError(
            f"the {arm.name}'s inverse kinematics needs ur-analytic-ik: pip install "
            "ur-analytic-ik (a dependency of the project: pip install -e .)"
        ) from None
    return URKinematics(robot, arm.dh_mm, getattr(ur_analytic_ik, arm.name), overrides)


register_family(
    KinematicsFamily(
        "opw", _opw, "OPW (ortho-parallel, spherical wrist): py-opw-kinematics, all eight branches"
    )
)
register_family(
    KinematicsFamily(
        "ur", _ur, "Universal Robots (DH, offset wrist): ur-analytic-ik, checked by its own FK"
    )
)
