"""safeteach: safe kinesthetic teaching for torque-controlled arms.

The robot model (``Model``), the safety-filtered Cartesian compliance controller
(``Controller``) and the simulator (``simulate``, ``sweep``) of the Rust crates, with numpy
float64 arrays in and out. Every error is a ``ValueError`` that names the argument at fault.
"""

from ._safeteach import Controller, Model, __version__, simulate, sweep

__all__ = ["Controller", "Model", "simulate", "sweep", "__version__"]
