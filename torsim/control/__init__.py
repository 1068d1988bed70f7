"""Drive control: the PT2 traction motor and the controllers that set its torque."""

from torsim.control.base import Controller, Measurement, make_controller, register_controller

__all__ = ["Controller", "Measurement", "make_controller", "register_controller"]
