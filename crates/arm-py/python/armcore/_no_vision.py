"""Stand-ins for the camera functions in a build of armcore without its vision part.

The wheels on PyPI leave vision out: it links OpenCV (and through Debian's OpenCV, LAPACK,
TBB and X11), which a wheel would have to carry and which a plain Python container lacks.
Each stand-in raises ``ImportError`` that names what to install.
"""

from __future__ import annotations

from typing import Any, Callable, NoReturn

from armcore._armcore import ArmError

MESSAGE = (
    "armcore.{name} needs armcore's vision part, which this build leaves out (the wheels "
    "carry no OpenCV). Install armcore from source to get it: on Debian/Ubuntu "
    "`sudo apt install libopencv-dev clang libclang-dev` and a Rust toolchain (rustup), then "
    "`pip install --no-binary armcore armcore` (or `pip install ./crates/arm-py` in the "
    "armkit repository). `arm-cli detect` and `arm-cli probe` have it too."
)


__all__ = [
    "VisionError",
    "back_project",
    "c270_intrinsics",
    "calibrate",
    "camera_view",
    "colour_mask",
    "detect",
    "find_line",
    "find_rings",
    "project",
    "render_checkerboard",
    "render_scene",
    "run_probe",
    "triangulate",
]


class VisionError(ArmError):
    """A camera or image error (raised only by builds with the vision part)."""


def _stand_in(name: str) -> Callable[..., Any]:
    def missing(*_args: Any, **_kwargs: Any) -> NoReturn:
        raise ImportError(MESSAGE.format(name=name), name="armcore._armcore")

    missing.__name__ = missing.__qualname__ = name
    missing.__doc__ = MESSAGE.format(name=name)
    return missing


back_project = _stand_in("back_project")
c270_intrinsics = _stand_in("c270_intrinsics")
calibrate = _stand_in("calibrate")
camera_view = _stand_in("camera_view")
colour_mask = _stand_in("colour_mask")
detect = _stand_in("detect")
find_line = _stand_in("find_line")
find_rings = _stand_in("find_rings")
project = _stand_in("project")
render_checkerboard = _stand_in("render_checkerboard")
render_scene = _stand_in("render_scene")
run_probe = _stand_in("run_probe")
triangulate = _stand_in("triangulate")
