"""The arms the instrument drives: their models and the maker's data (``ARM_MODELS``).

``[robot] model`` names an ``ArmModel``: its solver family, the maker's data (joint limits,
axis speeds, link radii, reach, and the family's kinematic parameters), where it plans the
default hemisphere from, and the driver that drives it (``[hardware] robot``). The
kinematics of each family are built in ``robogonio.plan.arms.kinematics_for``.

Models: the ABB IRB 1600-10/1.45 (the OPW family, its parameters the rig's ``[robot]``
keys) and the Universal Robots e-Series UR3e, UR5e, UR10e, UR16e (the UR family, their DH
parameters the maker's). A new arm of a known family is one ``register_arm``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from robogonio.registry import Registry

__all__ = ["ARM_MODELS", "ArmModel", "arm_defaults", "arm_model", "register_arm"]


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

    def shoulder_mm(self, robot) -> tuple:
        """The shoulder's place (radial out from J1 toward the work, height), mm: the OPW
        family's J2 axis (``a1``, ``c1`` of the rig's ``[robot]``), a DH arm's on the J1
        axis at ``d1``.
        """
        if self.dh_mm is None:
            return (float(robot.a1_mm), float(robot.c1_mm))
        return (0.0, float(self.dh_mm["d1"]))


#: The arms, by model name.
ARM_MODELS: Registry = Registry("robot model")
_ALIASES: dict = {}


def register_arm(arm: ArmModel) -> ArmModel:
    """Add an arm (its name and aliases must be new); returns it."""
    for alias in arm.aliases:
        if alias in ARM_MODELS or alias in _ALIASES:
            raise ValueError(f"a robot model named {alias!r} is registered already")
    ARM_MODELS.register(arm)
    _ALIASES.update(dict.fromkeys(arm.aliases, arm.name))
    return arm


def arm_model(name: str) -> ArmModel:
    """The arm of a model name or alias (a ValueError lists the models)."""
    return ARM_MODELS.lookup(_ALIASES.get(name, name))


def arm_defaults(model) -> dict:
    """The ``[robot]`` values of an arm from the maker's data ({} for an unknown model)."""
    try:
        arm = arm_model(model)
    except ValueError:
        return {}
    return {**arm.robot, "model": arm.name}


register_arm(ArmModel(
    "IRB 1600-10/1.45", "opw", "ABB IRB 1600-10/1.45 (the paper's arm), over Robot Web "
    "Services", "abb-rws", aliases=("abb-irb1600-10/1.45",)))  # fmt: skip


def _ur_arm(name: str, doc: str, maker: dict, **where) -> ArmModel:
    """A UR e-Series arm from the maker's data (``maker``: DH lengths ``dh`` (d1, a2, a3,
    d4, d5, d6) mm, ``reach`` mm, joint ``speeds`` deg/s, ``link`` and ``wrist`` radii mm)
    and where it plans from (``where``: ``centre_mm``, ``roll_distances_mm``,
    ``centre_search_mm``).
    """
    robot = {
        # The maker allows +-360 deg on every joint. The elbow is kept to +-165 deg, short
        # of where the forearm folds onto the upper arm (the safety check does not test
        # one link against another).
        "joint_limits_deg": [[-360.0, 360.0], [-360.0, 360.0], [-165.0, 165.0],
                             [-360.0, 360.0], [-360.0, 360.0], [-360.0, 360.0]],
        "axis_speed_deg_s": list(maker["speeds"]),
        # What the instrument asks of moveJ (the controller's limit is far higher).
        "axis_accel_deg_s2": [200.0] * 6,
        "link_radius_mm": maker["link"],
        "flange_radius_mm": maker["wrist"],
    }  # fmt: skip
    keys = ("d1", "a2", "a3", "d4", "d5", "d6")
    where = {"roll_distances_mm": (380.0, 480.0),
             "centre_search_mm": ((150.0, 500.0), (-100.0, 200.0)), **where}  # fmt: skip
    return register_arm(ArmModel(name, "ur", doc, "ur-rtde", robot=robot,
                                 dh_mm=dict(zip(keys, maker["dh"], strict=True)),
                                 reach_mm=maker["reach"], **where))  # fmt: skip


_ur_arm("ur3e", "Universal Robots UR3e, over RTDE (its 500 mm do not reach round the "
        "default 350 mm hemisphere: give it a smaller radius and centre)",
        {"dh": (151.85, -243.55, -213.2, 131.05, 85.35, 92.1), "reach": 500.0,
         "speeds": (180, 180, 180, 360, 360, 360), "link": 45.0, "wrist": 35.0})  # fmt: skip
_ur_arm("ur5e", "Universal Robots UR5e, over RTDE",
        {"dh": (162.5, -425.0, -392.2, 133.3, 99.7, 99.6), "reach": 850.0,
         "speeds": (180,) * 6, "link": 60.0, "wrist": 45.0},
        centre_mm=(250.0, 0.0, 50.0))  # fmt: skip
_ur_arm("ur10e", "Universal Robots UR10e, over RTDE",
        {"dh": (180.7, -612.7, -571.55, 174.15, 119.85, 116.55), "reach": 1300.0,
         "speeds": (120, 120, 180, 180, 180, 180), "link": 75.0, "wrist": 50.0},
        centre_mm=(500.0, 0.0, 100.0), roll_distances_mm=(400.0, 650.0),
        centre_search_mm=((300.0, 800.0), (-100.0, 300.0)))  # fmt: skip
_ur_arm("ur16e", "Universal Robots UR16e, over RTDE",
        {"dh": (180.7, -478.4, -360.0, 174.15, 119.85, 116.55), "reach": 900.0,
         "speeds": (120, 120, 180, 180, 180, 180), "link": 75.0, "wrist": 50.0},
        centre_mm=(250.0, 0.0, 50.0))  # fmt: skip
