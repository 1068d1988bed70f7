"""torsim — torsional vibration of driven railway wheelsets.

One way through the package: parameters → model → simulation → result → metrics → database →
figures. The names below are the public API (``torsim.__all__``, documented in docs/api.md);
everything else is private to torsim even where its name has no underscore, and may change
between minor releases without notice.

>>> import torsim
>>> vehicle = torsim.load_vehicle("br120")
>>> scenario = torsim.load_scenario("adhesion_step", [("scenario.duration", 0.5)])
>>> result = torsim.Simulation(vehicle, scenario).run()
>>> events = torsim.torsional_events(result)

The names are imported on first use (module ``__getattr__``, PEP 562): ``import torsim`` and
the command line's start load none of the numerical stack (tests/test_architecture.py).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

# public name → the module that defines it
_PUBLIC = {
    # parameters: the vehicle and the scenario
    "Vehicle": "torsim.config.parameters",
    "load_vehicle": "torsim.config.parameters",
    "with_overrides": "torsim.config.parameters",
    "Scenario": "torsim.config.scenario",
    "load_scenario": "torsim.config.scenario",
    # one run
    "Simulation": "torsim.run.simulation",
    "Result": "torsim.run.simulation",
    # analysis of a result (simulated or measured)
    "torsional_events": "torsim.analysis.events",
    "Event": "torsim.analysis.events",
    "stability_map": "torsim.analysis.stability",
    # campaigns and the database
    "CampaignSpec": "torsim.campaigns.spec",
    "load_campaign": "torsim.campaigns.spec",
    "run_campaign": "torsim.campaigns.runner",
    "CampaignReport": "torsim.campaigns.runner",
    "Store": "torsim.db.store",
    # measured rides
    "import_ride": "torsim.rides.importer",
    # plug-ins: contact laws and controllers
    "ContactLaw": "torsim.model.contact.laws",
    "CreepageLaw": "torsim.model.contact.creep_laws",
    "register_contact_law": "torsim.model.contact.laws",
    "Controller": "torsim.control.base",
    "Measurement": "torsim.control.base",
    "register_controller": "torsim.control.base",
    # errors
    "TorsimInputError": "torsim.errors",
    "SimulationFailed": "torsim.errors",
}

__all__ = [  # the same names as _PUBLIC (tests/test_api.py checks)
    "__version__",
    "Vehicle",
    "load_vehicle",
    "with_overrides",
    "Scenario",
    "load_scenario",
    "Simulation",
    "Result",
    "torsional_events",
    "Event",
    "stability_map",
    "CampaignSpec",
    "load_campaign",
    "run_campaign",
    "CampaignReport",
    "Store",
    "import_ride",
    "ContactLaw",
    "CreepageLaw",
    "register_contact_law",
    "Controller",
    "Measurement",
    "register_controller",
    "TorsimInputError",
    "SimulationFailed",
]

if TYPE_CHECKING:  # for type checkers and IDEs: the same names, imported eagerly
    from torsim.analysis.events import Event, torsional_events
    from torsim.analysis.stability import stability_map
    from torsim.campaigns.runner import CampaignReport, run_campaign
    from torsim.campaigns.spec import CampaignSpec, load_campaign
    from torsim.config.parameters import Vehicle, load_vehicle, with_overrides
    from torsim.config.scenario import Scenario, load_scenario
    from torsim.control.base import Controller, Measurement, register_controller
    from torsim.db.store import Store
    from torsim.errors import SimulationFailed, TorsimInputError
    from torsim.model.contact.creep_laws import CreepageLaw
    from torsim.model.contact.laws import ContactLaw, register_contact_law
    from torsim.rides.importer import import_ride
    from torsim.run.simulation import Result, Simulation

    __version__: str


def __getattr__(name: str) -> Any:
    """A public name, imported on first use; ``torsim.__version__`` from the installed
    package's metadata (importlib.metadata costs every start of the command line ~30 ms, and
    only runs and stored results need the version)."""
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("torsim")
        except PackageNotFoundError:  # running from a source tree without installation
            value = "0.0.0+unknown"
        globals()["__version__"] = value
        return value
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'torsim' has no attribute {name!r}")
    obj = getattr(import_module(module), name)
    globals()[name] = obj
    return obj


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
