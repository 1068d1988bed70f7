"""The drive train as an Exudyn rotational multibody system.

Each inertia is a ``Node1D`` (coordinate: rotation angle [rad], wheel side) carrying an
``ObjectRotationalMass1D``; each spring-damper is a ``CoordinateSpringDamper`` between the two
nodes' ``MarkerNodeCoordinate``s. Nothing is hard-wired to the class 120's six masses: any chain
or tree from the parameter set is built, with motor-side entries reflected by the gear ratio
(J_wheel = i² J_motor, k_wheel = i² k_motor, d_wheel = i² d_motor).

The same topology is available as plain matrices (:func:`chain_matrices`) for scipy-based
cross-checks and for the inertia identification, which needs thousands of evaluations.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import exudyn as exu
import exudyn.itemInterface as eii
import numpy as np

from torsim.config.parameters import DriveTrain


@dataclass
class DriveTrainHandles:
    """Indices of what :func:`add_drivetrain` put into an Exudyn system."""

    names: list[str]
    nodes: dict[str, int]
    markers: dict[str, int]
    springs: dict[str, int]
    ode2: dict[str, int] = field(default_factory=dict)  # global ODE2 index per inertia


def add_drivetrain(
    mbs: exu.MainSystem, drivetrain: DriveTrain, prefix: str = ""
) -> DriveTrainHandles:
    """Add the drive train's inertias and spring-dampers to ``mbs`` (all wheel side); the
    Exudyn item names start with ``prefix`` (one drive train per wheelset of a vehicle). The
    handles are keyed by the drive train's own names."""
    inertias = drivetrain.reflected_inertias()
    nodes, markers = {}, {}
    for name, inertia in inertias.items():
        node = mbs.AddNode(eii.Node1D(name=f"{prefix}{name}", referenceCoordinates=[0.0]))
        mbs.AddObject(
            eii.ObjectRotationalMass1D(
                name=f"{prefix}{name}_mass", nodeNumber=node, inertia=inertia
            )
        )
        nodes[name] = int(node)
        markers[name] = int(mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=node, coordinate=0)))
    springs = {}
    for name, (a, b, k, d) in drivetrain.reflected_springs().items():
        springs[name] = int(
            mbs.AddObject(
                eii.CoordinateSpringDamper(
                    name=f"{prefix}{name}",
                    markerNumbers=[markers[a], markers[b]],
                    stiffness=k,
                    damping=d,
                )
            )
        )
    return DriveTrainHandles(names=list(inertias), nodes=nodes, markers=markers, springs=springs)


def build_levitating(
    drivetrain: DriveTrain,
) -> tuple[exu.SystemContainer, exu.MainSystem, DriveTrainHandles]:
    """A system holding only the free ('levitating') drive train, assembled (article Fig. 7)."""
    sc = exu.SystemContainer()
    mbs = sc.AddSystem()
    handles = add_drivetrain(mbs, drivetrain)
    mbs.Assemble()
    handles.ode2 = {n: int(mbs.GetNodeODE2Index(handles.nodes[n])) for n in handles.names}
    return sc, mbs, handles


def chain_matrices(drivetrain: DriveTrain) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """(names, M, K, D): mass [kg m^2], stiffness [Nm/rad], damping [Nm s/rad] matrices."""
    inertias = drivetrain.reflected_inertias()
    names = list(inertias)
    index = {n: i for i, n in enumerate(names)}
    n = len(names)
    mass = np.diag([inertias[x] for x in names])
    stiff, damp = np.zeros((n, n)), np.zeros((n, n))
    for a, b, k, d in drivetrain.reflected_springs().values():
        i, j = index[a], index[b]
        for mat, val in ((stiff, k), (damp, d)):
            mat[i, i] += val
            mat[j, j] += val
            mat[i, j] -= val
            mat[j, i] -= val
    return names, mass, stiff, damp
