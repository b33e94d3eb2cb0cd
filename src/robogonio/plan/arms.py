"""The arms the instrument drives, and the one place their kinematics is built.

``[robot] model`` names an ``ArmModel`` of ``ARM_MODELS``: its solver family, the maker's
data (joint limits, axis speeds, link radii, reach, and the family's kinematic parameters)
and the driver that drives it (``[hardware] robot``). ``kinematics_for(cfg.robot)`` builds
the arm's ``Kinematics`` (``robogonio.plan.kinematics``); the planner, the safety check, the
motion model, the centre search, the drivers and the twin all take it from here.

Families (``KINEMATICS_FAMILIES``): ``opw`` (``OPWKinematics``: the ABB IRB 1600, its OPW
parameters the rig's ``[robot]`` keys) and ``ur`` (``URKinematics``: Universal Robots e-Series,
their DH parameters the maker's). A new arm of a known family is one ``ArmModel``; a new
family is one module with a ``Kinematics`` and one ``register_family``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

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
class ArmModel:
    """An arm: its ``name`` (``[robot] model``) and ``aliases``, its solver ``family``, the
    maker's data as ``[robot]`` values (``robot``; empty: the section's defaults, which are
    the IRB 1600's), the family's own parameters (``dh_mm`` for the UR family), its stated
    ``reach_mm`` (None: from its parameters), the photometric refinement's roll distances
    ``roll_distances_mm`` (from the board; within its reach), the ranges of x and z that
    ``plan --optimise-centre`` searches (``centre_search_mm``), a hemisphere ``centre_mm``
    from which it plans
    the default 7.5 deg hemisphere with every check passed (None: it cannot, or the rig's
    default is its own), the ``driver`` that drives it and a line of ``doc``.
    """

    name: str
    family: str
    doc: str
    driver: str
    aliases: tuple = ()
    robot: dict = field(default_factory=dict)
    dh_mm: dict | None = None
    reach_mm: float | None = None
    centre_mm: tuple | None = None
    roll_distances_mm: tuple = (400.0, 650.0)
    centre_search_mm: tuple = ((400.0, 900.0), (0.0, 400.0))


@dataclass(frozen=True)
class KinematicsFamily:
    """A solver family: ``build(robot: RobotConfig, arm: ArmModel, overrides) ->
    Kinematics``, and the shoulder's place ``shoulder(robot, arm) -> (radial, height)`` mm
    (the reach check measures from it).
    """

    name: str
    build: Callable
    shoulder: Callable
    doc: str


#: The arms, by model name.
ARM_MODELS: Registry = Registry("robot model")
#: The kinematics families, by name.
KINEMATICS_FAMILIES: Registry = Registry("kinematics family")


def register_arm(arm: ArmModel) -> ArmModel:
    """Add an arm (its name and aliases must be new); returns it."""
    for alias in arm.aliases:
        if alias in ARM_MODELS or alias in _ALIASES:
            raise ValueError(f"a robot model named {alias!r} is registered already")
    ARM_MODELS.register(arm)
    _ALIASES.update(dict.fromkeys(arm.aliases, arm.name))
    return arm


def register_family(family: KinematicsFamily) -> KinematicsFamily:
    """Add a kinematics family; returns it."""
    return KINEMATICS_FAMILIES.register(family)


_ALIASES: dict = {}


def arm_model(name: str) -> ArmModel:
    """The arm of a model name or alias (a ValueError lists the models)."""
    return ARM_MODELS.lookup(_ALIASES.get(name, name))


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


register_family(KinematicsFamily(
    "opw", _opw, lambda r, a: (r.a1_mm, r.c1_mm),
    "OPW (ortho-parallel, spherical wrist): py-opw-kinematics, all eight branches"))  # fmt: skip
register_family(KinematicsFamily(
    "ur", _ur, lambda r, a: (0.0, a.dh_mm["d1"]),
    "Universal Robots (DH, offset wrist): ur-analytic-ik, checked by its own FK"))  # fmt: skip

register_arm(ArmModel(
    "IRB 1600-10/1.45", "opw", "ABB IRB 1600-10/1.45 (the paper's arm), over Robot Web "
    "Services", "abb-rws", aliases=("abb-irb1600-10/1.45",)))  # fmt: skip


def _ur_arm(name, dh, reach, speeds, link_mm, flange_mm, centre, doc, rolls=(380.0, 480.0),
            search=((150.0, 500.0), (-100.0, 200.0))):  # fmt: skip
    """A UR e-Series arm from the maker's data: DH lengths (d1, a2, a3, d4, d5, d6) mm,
    reach mm, joint speeds deg/s, link and wrist radii mm.
    """
    robot = {
        # The maker allows +-360 deg on every joint. The elbow is kept to +-165 deg, short
        # of where the forearm folds onto the upper arm (the safety check does not test
        # one link against another).
        "joint_limits_deg": [[-360.0, 360.0], [-360.0, 360.0], [-165.0, 165.0],
                             [-360.0, 360.0], [-360.0, 360.0], [-360.0, 360.0]],
        "axis_speed_deg_s": list(speeds),
        # What the instrument asks of moveJ (the controller's limit is far higher).
        "axis_accel_deg_s2": [200.0] * 6,
        "link_radius_mm": link_mm,
        "flange_radius_mm": flange_mm,
    }  # fmt: skip
    keys = ("d1", "a2", "a3", "d4", "d5", "d6")
    return register_arm(ArmModel(name, "ur", doc, "ur-rtde", robot=robot,
                                 dh_mm=dict(zip(keys, dh, strict=True)), reach_mm=reach,
                                 centre_mm=centre, roll_distances_mm=rolls,
                                 centre_search_mm=search))  # fmt: skip


_ur_arm("ur3e", (151.85, -243.55, -213.2, 131.05, 85.35, 92.1), 500.0,
        (180, 180, 180, 360, 360, 360), 45.0, 35.0, None,
        "Universal Robots UR3e, over RTDE (its 500 mm do not reach round the default "
        "350 mm hemisphere: give it a smaller radius and centre)")  # fmt: skip
_ur_arm("ur5e", (162.5, -425.0, -392.2, 133.3, 99.7, 99.6), 850.0,
        (180,) * 6, 60.0, 45.0, (250.0, 0.0, 50.0),
        "Universal Robots UR5e, over RTDE")  # fmt: skip
_ur_arm("ur10e", (180.7, -612.7, -571.55, 174.15, 119.85, 116.55), 1300.0,
        (120, 120, 180, 180, 180, 180), 75.0, 50.0, (500.0, 0.0, 100.0),
        "Universal Robots UR10e, over RTDE", rolls=(400.0, 650.0),
        search=((300.0, 800.0), (-100.0, 300.0)))  # fmt: skip
_ur_arm("ur16e", (180.7, -478.4, -360.0, 174.15, 119.85, 116.55), 900.0,
        (120, 120, 180, 180, 180, 180), 75.0, 50.0, (250.0, 0.0, 50.0),
        "Universal Robots UR16e, over RTDE")  # fmt: skip
