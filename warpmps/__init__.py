"""warpmps: water and drift wood by the 3D MPS particle method, on NVIDIA Warp (CPU and CUDA)."""

__version__ = "0.1.0"

from .config import Case, ConfigError, RunConfig, SolverConfig  # noqa: E402
from .scene import Scene, load_scene_file, register_case, unregister_case  # noqa: E402
from .builder import SceneBuilder  # noqa: E402
from .recorder import Recorder  # noqa: E402
from .scenes import case_names, make_case  # noqa: E402
from .simulation import Simulation  # noqa: E402
from .solver import GuardTrip  # noqa: E402
from . import diagnostics, emitters, stability, study  # noqa: E402,F401  (warpmps.study.error_vs_runtime, warpmps.stability.run_all)

__all__ = ["Case", "ConfigError", "GuardTrip", "Recorder", "RunConfig", "Scene", "SceneBuilder", "Simulation", "SolverConfig", "case_names",
           "load_scene_file", "make_case", "register_case", "unregister_case", "__version__"]
