# Hand-written stubs of the native module, checked by mypy.stubtest in the test suite.
# Shapes: one configuration (4,) or a batch (N, 4); outputs (...) or (N, ...). SI units.
import os
from typing import Callable, Literal, Optional, Union, final

import numpy as np
import numpy.typing as npt

__version__: str
__all__ = [
    "Arm",
    "ArmError",
    "ArmModel",
    "Bus",
    "BusError",
    "BusTimeout",
    "CalibrationError",
    "CirclePlan",
    "ExportError",
    "IkSolution",
    "JointLimitError",
    "ModelFileError",
    "NumericalError",
    "ServoError",
    "Session",
    "SingularError",
    "UnreachableError",
    "UnsupportedModelError",
    "VisionError",
    "__version__",
    "back_project",
    "bias_torques",
    "c270_intrinsics",
    "calibrate",
    "camera_optical_pose",
    "camera_pose",
    "camera_view",
    "circle_configurations",
    "circle_points",
    "colour_mask",
    "condition_number",
    "coriolis_matrix",
    "detect",
    "export_lerobot",
    "find_line",
    "find_rings",
    "forward_dynamics",
    "frames",
    "gravity_torques",
    "ik_all",
    "ik_branch",
    "ik_closest",
    "ik_o4_x4z",
    "inverse_dynamics",
    "inverse_velocity",
    "jacobian_camera",
    "jacobian_point",
    "jacobian_stylus",
    "kinetic_energy",
    "load_model_file",
    "manipulability",
    "mass_matrix",
    "model_file_text",
    "pitch",
    "plan",
    "potential_energy",
    "project",
    "quintic",
    "quintic_trajectory",
    "reachable",
    "render_checkerboard",
    "render_scene",
    "rnea",
    "run_circle",
    "run_probe",
    "run_task",
    "singular_values",
    "static_torques",
    "static_torques_tip_force",
    "step",
    "stylus_pose",
    "triangulate",
    "task_jacobian",
    "tip_position",
]

_FloatArray = npt.NDArray[np.float64]
_BoolArray = npt.NDArray[np.bool_]
_ArrayLike = npt.ArrayLike
_Branch = Literal["front_up", "front_down", "flipped_up", "flipped_down"]

class ArmError(Exception): ...
class UnreachableError(ArmError): ...
class JointLimitError(ArmError): ...
class SingularError(ArmError): ...
class UnsupportedModelError(ArmError): ...
class NumericalError(ArmError): ...

@final
class ArmModel:
    def __new__(
        cls,
        *,
        base: Optional[ArmModel] = None,
        dh: Optional[_ArrayLike] = None,
        tool: Optional[_ArrayLike] = None,
        camera: Optional[_ArrayLike] = None,
        limits: Optional[_ArrayLike] = None,
        masses: Optional[_ArrayLike] = None,
        coms: Optional[_ArrayLike] = None,
        inertias: Optional[_ArrayLike] = None,
        gravity: Optional[_ArrayLike] = None,
    ) -> ArmModel: ...
    @staticmethod
    def dtu(i0: Optional[float] = None) -> ArmModel: ...
    @property
    def dh(self) -> _FloatArray: ...
    @property
    def tool(self) -> _FloatArray: ...
    @property
    def camera(self) -> _FloatArray: ...
    @property
    def limits(self) -> _FloatArray: ...
    @property
    def masses(self) -> _FloatArray: ...
    @property
    def coms(self) -> _FloatArray: ...
    @property
    def inertias(self) -> _FloatArray: ...
    @property
    def gravity(self) -> _FloatArray: ...
    def check_limits(self, q: _ArrayLike) -> None: ...

@final
class IkSolution:
    @property
    def q(self) -> _FloatArray: ...
    @property
    def branch(self) -> _Branch: ...
    @property
    def pitch(self) -> float: ...
    @property
    def valid(self) -> bool: ...
    @property
    def violation(self) -> Optional[tuple[int, float, float, float]]: ...

def frames(
    q: _ArrayLike, *, model: Optional[ArmModel] = None, out: Optional[_FloatArray] = None
) -> _FloatArray: ...
def stylus_pose(
    q: _ArrayLike, *, model: Optional[ArmModel] = None, out: Optional[_FloatArray] = None
) -> _FloatArray: ...
def camera_pose(
    q: _ArrayLike, *, model: Optional[ArmModel] = None, out: Optional[_FloatArray] = None
) -> _FloatArray: ...
def camera_optical_pose(
    q: _ArrayLike, *, model: Optional[ArmModel] = None, out: Optional[_FloatArray] = None
) -> _FloatArray: ...
def tip_position(
    q: _ArrayLike, *, model: Optional[ArmModel] = None, out: Optional[_FloatArray] = None
) -> _FloatArray: ...
def pitch(
    q: _ArrayLike, *, model: Optional[ArmModel] = None, out: Optional[_FloatArray] = None
) -> Union[float, _FloatArray]: ...
def jacobian_stylus(
    q: _ArrayLike, *, model: Optional[ArmModel] = None, out: Optional[_FloatArray] = None
) -> _FloatArray: ...
def jacobian_camera(
    q: _ArrayLike, *, model: Optional[ArmModel] = None, out: Optional[_FloatArray] = None
) -> _FloatArray: ...
def jacobian_point(
    q: _ArrayLike, point: _ArrayLike, *, model: Optional[ArmModel] = None, out: Optional[_FloatArray] = None
) -> _FloatArray: ...
def task_jacobian(
    q: _ArrayLike, *, model: Optional[ArmModel] = None, out: Optional[_FloatArray] = None
) -> _FloatArray: ...
def inverse_velocity(
    q: _ArrayLike,
    v: _ArrayLike,
    pitch_rate: Optional[_ArrayLike] = None,
    *,
    model: Optional[ArmModel] = None,
) -> _FloatArray: ...
def singular_values(j: _ArrayLike) -> _FloatArray: ...
def condition_number(j: _ArrayLike) -> Union[float, _FloatArray]: ...
def manipulability(j: _ArrayLike) -> Union[float, _FloatArray]: ...
def static_torques(j: _ArrayLike, wrench: _ArrayLike) -> _FloatArray: ...
def static_torques_tip_force(
    q: _ArrayLike,
    force: Optional[_ArrayLike] = None,
    *,
    model: Optional[ArmModel] = None,
    out: Optional[_FloatArray] = None,
) -> _FloatArray: ...
def ik_all(
    position: _ArrayLike, pitch: _ArrayLike, *, model: Optional[ArmModel] = None
) -> Union[list[IkSolution], tuple[_FloatArray, _BoolArray, _BoolArray]]: ...
def ik_branch(
    position: _ArrayLike,
    pitch: _ArrayLike,
    branch: str = "front_up",
    *,
    check_limits: bool = True,
    model: Optional[ArmModel] = None,
) -> _FloatArray: ...
def ik_closest(
    position: _ArrayLike, pitch: _ArrayLike, q_ref: _ArrayLike, *, model: Optional[ArmModel] = None
) -> _FloatArray: ...
def ik_o4_x4z(o4: _ArrayLike, x4z: float, *, model: Optional[ArmModel] = None) -> list[IkSolution]: ...
def reachable(
    position: _ArrayLike, pitch: _ArrayLike, *, model: Optional[ArmModel] = None
) -> Union[bool, _BoolArray]: ...
def circle_configurations(
    n: int = 37,
    *,
    centre: Optional[_ArrayLike] = None,
    radius: float = 0.032,
    pitch: float = 0.0,
    branch: str = "front_up",
    model: Optional[ArmModel] = None,
) -> _FloatArray: ...
def circle_points(n: int = 37, *, centre: Optional[_ArrayLike] = None, radius: float = 0.032) -> _FloatArray: ...

# ---- dynamics (problem 10)
def mass_matrix(q: _ArrayLike, *, model: Optional[ArmModel] = None) -> _FloatArray: ...
def coriolis_matrix(q: _ArrayLike, qd: _ArrayLike, *, model: Optional[ArmModel] = None) -> _FloatArray: ...
def gravity_torques(q: _ArrayLike, *, model: Optional[ArmModel] = None) -> _FloatArray: ...
def inverse_dynamics(
    q: _ArrayLike, qd: _ArrayLike, qdd: _ArrayLike, *, model: Optional[ArmModel] = None
) -> _FloatArray: ...
def rnea(q: _ArrayLike, qd: _ArrayLike, qdd: _ArrayLike, *, model: Optional[ArmModel] = None) -> _FloatArray: ...
def bias_torques(q: _ArrayLike, qd: _ArrayLike, *, model: Optional[ArmModel] = None) -> _FloatArray: ...
def forward_dynamics(
    q: _ArrayLike, qd: _ArrayLike, tau: _ArrayLike, *, model: Optional[ArmModel] = None
) -> _FloatArray: ...
def step(
    q: _ArrayLike, qd: _ArrayLike, tau: _ArrayLike, dt: float, *, model: Optional[ArmModel] = None
) -> tuple[_FloatArray, _FloatArray]: ...
def kinetic_energy(
    q: _ArrayLike, qd: _ArrayLike, *, model: Optional[ArmModel] = None
) -> Union[float, _FloatArray]: ...
def potential_energy(q: _ArrayLike, *, model: Optional[ArmModel] = None) -> Union[float, _FloatArray]: ...

# ---- trajectories and the circle plan (problems 3, 6-10)
def quintic(start: _ArrayLike, end: _ArrayLike, duration: float) -> _FloatArray: ...
def quintic_trajectory(
    knots: _ArrayLike, segment_time: float, t: _ArrayLike
) -> tuple[_FloatArray, _FloatArray, _FloatArray, _FloatArray]: ...
@final
class CirclePlan:
    @property
    def configurations(self) -> _FloatArray: ...
    @property
    def phi(self) -> _FloatArray: ...
    @property
    def condition(self) -> _FloatArray: ...
    @property
    def tau_payload(self) -> _FloatArray: ...
    @property
    def tau_gravity(self) -> _FloatArray: ...
    @property
    def knots(self) -> _FloatArray: ...
    @property
    def segments(self) -> Optional[_FloatArray]: ...
    @property
    def t(self) -> _FloatArray: ...
    @property
    def q(self) -> _FloatArray: ...
    @property
    def qd(self) -> _FloatArray: ...
    @property
    def qdd(self) -> _FloatArray: ...
    @property
    def tip(self) -> _FloatArray: ...
    @property
    def deviation(self) -> _FloatArray: ...
    @property
    def sample_condition(self) -> _FloatArray: ...
    @property
    def tau(self) -> _FloatArray: ...
    @property
    def deviation_max(self) -> float: ...
    @property
    def deviation_rms(self) -> float: ...
    @property
    def peak_total(self) -> _FloatArray: ...
    @property
    def stall_ratio(self) -> float: ...

def plan(
    *,
    centre: Optional[_ArrayLike] = None,
    radius: Optional[float] = None,
    pitch: Optional[float] = None,
    branch: str = "front_up",
    configurations: Optional[int] = None,
    knots: Optional[int] = None,
    segment_time: Optional[float] = None,
    knot_speed: Optional[float] = None,
    samples: Optional[int] = None,
    interpolant: Literal["quintic", "joint_spline", "task_spline", "exact_circle"] = "quintic",
    payload: Optional[float] = None,
    model: Optional[ArmModel] = None,
) -> CirclePlan: ...

# ---- the bus and the arm
class BusError(ArmError): ...
class BusTimeout(BusError): ...
class ServoError(ArmError): ...
class CalibrationError(ArmError): ...

@final
class Bus:
    @staticmethod
    def simulated(protocol: int = 1) -> Bus: ...
    @staticmethod
    def open(port: str, baud: int = 1000000, protocol: int = 1) -> Bus: ...
    def ping(self, id: int) -> dict[str, Optional[int]]: ...
    def scan(self, ids: Optional[list[int]] = None) -> list[dict[str, int]]: ...
    def read(self, id: int, address: int, length: int) -> bytes: ...
    def write(self, id: int, address: int, data: bytes) -> None: ...
    def sync_write(self, address: int, data: dict[int, bytes]) -> None: ...
    def read_group(
        self, address: int, length: int, ids: list[int], mode: str = "auto"
    ) -> dict[int, bytes]: ...
    def bulk_read(self, entries: list[tuple[int, int, int]], fast: bool = False) -> list[bytes]: ...
    def reg_write(self, id: int, address: int, data: bytes) -> None: ...
    def action(self, id: int = 254) -> None: ...
    def reboot(self, id: int) -> None: ...
    def close(self) -> None: ...
    def __enter__(self) -> Bus: ...
    def __exit__(self, *_args: object) -> bool: ...

@final
class Arm:
    @staticmethod
    def simulated(protocol: int = 1) -> Arm: ...
    @staticmethod
    def open(port: Optional[str] = None, *, calibration: Optional[str] = None, protocol: int = 1) -> Arm: ...
    @property
    def is_simulated(self) -> bool: ...
    def positions(self) -> _FloatArray: ...
    def state(self) -> dict[str, _FloatArray]: ...
    def torque_on(self) -> None: ...
    def write_servo_limits(self) -> None: ...
    def torque_off(self) -> None: ...
    def command(self, q: _ArrayLike) -> None: ...
    def wait(self, seconds: float) -> None: ...
    def now(self) -> float: ...
    def move_to(self, q: _ArrayLike, duration: float, *, rate_hz: float = 50.0) -> dict[str, object]: ...
    def follow(
        self,
        trajectory: _ArrayLike | Callable[[float], _ArrayLike],
        rate_hz: float,
        *,
        duration: Optional[float] = None,
    ) -> dict[str, object]: ...
    def close(self, rest: bool = True) -> None: ...
    def __enter__(self) -> Arm: ...
    def __exit__(self, *exc: object) -> bool: ...

# ---- vision on numpy images (H, W, 3) uint8
class VisionError(ArmError): ...

_U8Image = npt.NDArray[np.uint8]

def c270_intrinsics() -> dict[str, object]: ...
def detect(
    image: _U8Image,
    *,
    params: Literal["red", "all", "hsv", "report"] | dict[str, object] | None = None,
    format: Literal["bgr", "rgb"] = "bgr",
) -> dict[str, npt.NDArray[np.generic]]: ...
def colour_mask(
    image: _U8Image,
    *,
    params: Literal["red", "all", "hsv", "report"] | dict[str, object] | None = None,
    format: Literal["bgr", "rgb"] = "bgr",
) -> _U8Image: ...
def triangulate(
    pixels: _ArrayLike, cameras: _ArrayLike, *, intrinsics: Optional[dict[str, object]] = None
) -> dict[str, object]: ...
def find_line(
    image: _U8Image,
    camera: _ArrayLike,
    pen_m: float,
    *,
    table_z: float = 0.0,
    intrinsics: Optional[dict[str, object]] = None,
) -> _FloatArray: ...
def find_rings(
    image: _U8Image,
    camera: _ArrayLike,
    pen_m: float,
    *,
    table_z: float = 0.0,
    intrinsics: Optional[dict[str, object]] = None,
) -> list[dict[str, object]]: ...
def camera_view(
    xy: _ArrayLike, height: float = 0.15, *, table_z: float = 0.0, model: Optional[ArmModel] = None
) -> tuple[_FloatArray, _FloatArray]: ...
def back_project(
    pixels: _ArrayLike, camera: _ArrayLike, *, plane_z: float = 0.0, intrinsics: Optional[dict[str, object]] = None
) -> _FloatArray: ...
def project(
    points: _ArrayLike, camera: _ArrayLike, *, intrinsics: Optional[dict[str, object]] = None
) -> _FloatArray: ...
def render_scene(
    camera: _ArrayLike,
    *,
    seed: int = 0,
    n_candies: int = 18,
    noise_sigma: float = 3.0,
    table_z: float = 0.0,
    intrinsics: Optional[dict[str, object]] = None,
) -> tuple[_U8Image, list[tuple[str, _FloatArray]]]: ...
def render_checkerboard(
    board_in_camera: _ArrayLike,
    *,
    cols: int = 9,
    rows: int = 6,
    square_m: float = 0.025,
    noise_sigma: float = 2.0,
    seed: int = 0,
    intrinsics: Optional[dict[str, object]] = None,
) -> _U8Image: ...
def calibrate(
    images: list[_U8Image], *, cols: int = 9, rows: int = 6, square_m: float = 0.025
) -> dict[str, object]: ...

# ---- the tasks and model files
class ModelFileError(ArmError): ...

# ---- recordings as datasets
class ExportError(ArmError): ...

def export_lerobot(
    out_dir: Union[str, os.PathLike[str]],
    recordings: Union[str, os.PathLike[str], list[Union[str, os.PathLike[str]]], tuple[Union[str, os.PathLike[str]], ...]],
    fps: Optional[int] = None,
    *,
    force: bool = False,
    video: bool = True,
    robot_type: str = "dtu_arm_ax12",
) -> dict[str, object]: ...

def run_task(
    name: str,
    *,
    task: Union[dict[str, object], str, os.PathLike[str], None] = None,
    record: Optional[str] = None,
    overwrite: bool = False,
    port: Optional[str] = None,
    calibration: Optional[str] = None,
    protocol: int = 1,
    model: Optional[ArmModel] = None,
) -> dict[str, object]: ...
def run_circle(
    *,
    task: Union[dict[str, object], str, os.PathLike[str], None] = None,
    record: Optional[str] = None,
    overwrite: bool = False,
    port: Optional[str] = None,
    calibration: Optional[str] = None,
    protocol: int = 1,
    model: Optional[ArmModel] = None,
) -> dict[str, object]: ...
def run_probe(
    *,
    task: Union[dict[str, object], str, os.PathLike[str], None] = None,
    seed: Optional[int] = None,
    candies: Optional[int] = None,
    record: Optional[str] = None,
    overwrite: bool = False,
    port: Optional[str] = None,
    calibration: Optional[str] = None,
    protocol: int = 1,
    model: Optional[ArmModel] = None,
) -> dict[str, object]: ...
def load_model_file(path: Optional[str] = None) -> ArmModel: ...
def model_file_text(model: Optional[ArmModel] = None, *, name: Optional[str] = None) -> str: ...

# ---- the run session and its task kit
@final
class Session:
    @staticmethod
    def simulated(
        *,
        record: Optional[Union[str, os.PathLike[str]]] = None,
        overwrite: bool = False,
        live: Optional[Union[bool, str]] = None,
        seed: int = 11,
        fast: bool = True,
        model: Optional[ArmModel] = None,
        candies: int = 20,
    ) -> Session: ...
    def draw(self, marks: list[dict[str, object]]) -> None: ...
    def trace(self, points: _ArrayLike, speed: float = 0.02) -> dict[str, object]: ...
    def move_to(self, q: _ArrayLike) -> _FloatArray: ...
    def move_tip(self, point: _ArrayLike, pitch: float = 0.0) -> _FloatArray: ...
    def touch(self, table_xy: _ArrayLike) -> dict[str, object]: ...
    def camera_pose(self) -> _FloatArray: ...
    def look(self) -> _U8Image: ...
    def positions(self) -> _FloatArray: ...
    def close(self) -> None: ...
    def __enter__(self) -> Session: ...
    def __exit__(self, *_exc: object) -> bool: ...
