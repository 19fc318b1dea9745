"""armcore: kinematics, dynamics, hardware and grading helpers for the DTU 34753 robot arm.

Every function works in SI units (m, rad, s, kg, N m) on numpy arrays. Per-configuration
functions take one configuration ``q`` of shape ``(4,)`` or a batch ``(N, 4)`` and return
``(...)`` or ``(N, ...)``; batches run in Rust without the GIL. Wrong shapes, dtypes, NaN or
infinite values raise ``ValueError`` naming the argument; domain failures raise a subclass
of :class:`ArmError`. The default model is the course's arm, ``ArmModel.dtu()``; every
function takes ``model=`` to use another.
"""

from armcore._armcore import (
    ArmError,
    ArmModel,
    IkSolution,
    JointLimitError,
    NumericalError,
    SingularError,
    UnreachableError,
    UnsupportedModelError,
    __version__,
    camera_optical_pose,
    camera_pose,
    circle_configurations,
    circle_points,
    condition_number,
    frames,
    ik_all,
    ik_branch,
    ik_closest,
    ik_o4_x4z,
    inverse_velocity,
    jacobian_camera,
    jacobian_point,
    jacobian_stylus,
    manipulability,
    pitch,
    reachable,
    singular_values,
    static_torques,
    static_torques_tip_force,
    stylus_pose,
    task_jacobian,
    tip_position,
)
from armcore import reference

__all__ = [
    "ArmError",
    "ArmModel",
    "IkSolution",
    "JointLimitError",
    "NumericalError",
    "SingularError",
    "UnreachableError",
    "UnsupportedModelError",
    "__version__",
    "camera_optical_pose",
    "camera_pose",
    "circle_configurations",
    "circle_points",
    "condition_number",
    "frames",
    "ik_all",
    "ik_branch",
    "ik_closest",
    "ik_o4_x4z",
    "inverse_velocity",
    "jacobian_camera",
    "jacobian_point",
    "jacobian_stylus",
    "manipulability",
    "pitch",
    "reachable",
    "reference",
    "singular_values",
    "static_torques",
    "static_torques_tip_force",
    "stylus_pose",
    "task_jacobian",
    "tip_position",
]
