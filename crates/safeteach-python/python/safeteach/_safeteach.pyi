"""Type stubs of safeteach's native module (crates/safeteach-python/src)."""

from os import PathLike
from typing import Any, Mapping, Optional, Sequence, Tuple, TypedDict, Union

import numpy as np
import numpy.typing as npt

__version__: str

ArrayLike = Union[npt.NDArray[np.float64], Sequence[float]]
MatrixLike = Union[npt.NDArray[np.float64], Sequence[Sequence[float]]]
Vector = npt.NDArray[np.float64]
Matrix = npt.NDArray[np.float64]
Path = Union[str, "PathLike[str]"]

class Model:
    """A fixed-base serial arm with revolute joints (1 to 7 degrees of freedom)."""

    @staticmethod
    def from_urdf(
        path: Path,
        tool: str,
        lock: Optional[Mapping[str, float]] = None,
        base: Optional[str] = None,
        inertia: str = "physical",
    ) -> Model: ...
    @staticmethod
    def builtin(name: str) -> Model:
        """"panda6" (joint 7 locked at -pi/2, the paper's arm), "panda7", "fr3" (the FR3 with the hand, tool hand_tcp)."""
    @property
    def dof(self) -> int: ...
    @property
    def name(self) -> str: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def tool_frame(self) -> str: ...
    @property
    def base_link(self) -> str: ...
    @property
    def limits(self) -> dict[str, Vector]:
        """lower, upper (rad), velocity (rad/s), effort (Nm)."""
    def mass_matrix(self, q: ArrayLike) -> Matrix:
        """M(q), (N, N)."""
    def gravity(self, q: ArrayLike) -> Vector:
        """G(q), (N,)."""
    def coriolis(self, q: ArrayLike, dq: ArrayLike) -> Vector:
        """C(q, dq) dq, (N,)."""
    def jacobian(self, q: ArrayLike) -> Matrix:
        """(6, N): [linear; angular], base axes at the tool origin."""
    def pose(self, q: ArrayLike) -> Tuple[Vector, Matrix]:
        """Tool pose (p (3,), R (3, 3)) in the base frame."""
    def forward_dynamics(self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike) -> Vector:
        """M^-1 (tau - C dq - G), (N,)."""

class StepOutput(TypedDict):
    tau: Vector
    tau_without_gravity: Vector
    status: str
    flags: list[str]
    h: Vector
    u: Vector
    k: Matrix
    d: Matrix
    tank_energy: float

class Controller:
    """The safety-filtered Cartesian compliance controller of a model."""

    def __init__(
        self,
        model: Model,
        settings: Optional[Mapping[str, Any]] = None,
        obstacles: Optional[Sequence[Mapping[str, Any]]] = None,
    ) -> None: ...
    def step(
        self,
        t: float,
        q: ArrayLike,
        dq: ArrayLike,
        tau_ext: ArrayLike,
        reference: Tuple[ArrayLike, MatrixLike],
        reference_velocity: Optional[Tuple[ArrayLike, ArrayLike]] = None,
    ) -> StepOutput: ...
    def set_obstacle(
        self, index: int, obstacle: Mapping[str, Any], velocity: Optional[ArrayLike] = None
    ) -> None: ...
    @property
    def dof(self) -> int: ...
    @property
    def tank_energy(self) -> float: ...
    @property
    def k_c(self) -> float: ...
    @property
    def settings(self) -> dict[str, Any]: ...
    @property
    def obstacles(self) -> list[dict[str, Any]]: ...

def simulate(path: Optional[Path], out: Optional[Path] = None) -> dict[str, Any]:
    """Runs a scenario file (None: the built-in egg); the summary (summary.json) as a dict."""

def sweep(
    path: Optional[Path],
    runs: int,
    seed: int,
    forms: Optional[Sequence[str]] = None,
    duration: Optional[float] = None,
) -> dict[str, Any]:
    """A sweep of the scenario's [sweep] table; the content of sweep.json as a dict."""
