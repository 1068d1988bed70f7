"""Drive control: the PT2 traction motor and the controllers that set its torque.

The built-in controllers are declared by name in torsim/plugins/registry.py (``control.kind``),
the way a plug-in's entry point is: no controller module registers itself.
"""

from torsim.control.base import (
    Controller,
    Measurement,
    build_controller,
    controller_kinds,
    make_controller,
    register_controller,
)
from torsim.control.protection import ProtectionParams

__all__ = [
    "Controller",
    "Measurement",
    "ProtectionParams",
    "build_controller",
    "controller_kinds",
    "make_controller",
    "register_controller",
]
