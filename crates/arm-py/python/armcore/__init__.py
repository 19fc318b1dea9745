"""armcore: kinematics, dynamics, hardware and grading helpers for the DTU 34753 robot arm.

Every function works in SI units (m, rad, s, kg, N m) on numpy arrays. Per-configuration
functions take one configuration ``q`` of shape ``(4,)`` or a batch ``(N, 4)`` and return
``(...)`` or ``(N, ...)``; batches run in Rust without the GIL. Wrong shapes, dtypes, NaN or
infinite values raise ``ValueError`` naming the argument; domain failures raise a subclass
of :class:`ArmError`. The default model is the course's arm, ``ArmModel.dtu()``; every
function takes ``model=`` to use another.

The camera functions (``detect``, ``back_project``, ``calibrate``, ``render_scene``,
``run_probe``, ...) need the vision part, which links OpenCV: source builds have it, the
wheels leave it out (``HAS_VISION`` says which); without it they raise ``ImportError``
naming what to install.
"""

# Every name of the native module: its ``__all__``, typed in _armcore.pyi (importing
# ``__all__`` under its own name is how mypy, and so stubtest, learns this package's).
from armcore._armcore import *  # noqa: F403
from armcore._armcore import __all__ as __all__
from armcore import _armcore

HAS_VISION = hasattr(_armcore, "detect")
if not HAS_VISION:  # a build without the camera part (the wheels): stand-ins that say so
    from armcore._no_vision import *  # type: ignore[assignment]  # noqa: F403

from armcore import _display, _no_vision, reference

ArmModel._repr_html_ = _display.arm_model_html  # type: ignore[attr-defined]
CirclePlan._repr_html_ = _display.circle_plan_html  # type: ignore[attr-defined]
CirclePlan._repr_png_ = _display.circle_plan_png  # type: ignore[attr-defined]

# With this package's own names, and the vision stand-ins in a build without vision.
__all__ = [*__all__, "HAS_VISION", "reference"]
if not HAS_VISION:
    __all__ += _no_vision.__all__
__all__.sort()
