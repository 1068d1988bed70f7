"""The physics, no I/O: the drive train, its modes, the vehicle's modes, resistance, axle-load
transfer (static and in time), the axle's strength formulas and the wheel–rail contact
(contact/). Built from the parameters of torsim.config (docs/internals.md)."""
