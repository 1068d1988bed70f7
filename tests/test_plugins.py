"""Plug-ins reach every process: a contact law from an installed package's entry point is found
by a campaign's pool workers and by the workers of a Dask cluster; the same law registered only
in a script is refused for a campaign on two workers, in one line (torsim/plugins/__init__.py).

The package is built here, in a temporary folder, and installed into a virtual environment of
its own over this suite's (its packages visible through a ``.pth`` file), so that the suite's
environment is left as it was."""

from __future__ import annotations

import json
import site
import subprocess
import sys
import textwrap
import venv
from pathlib import Path

import pytest

from torsim.campaigns.runner import run_campaign
from torsim.campaigns.spec import CampaignSpec, expand_cases, load_campaign
from torsim.db.store import Store
from torsim.errors import TorsimInputError
from torsim.model.contact.creep_laws import CreepageLaw
from torsim.model.contact.laws import _REGISTRY, register_contact_law

PLUGIN_LAW = "tanh_plugin"

LAW_SOURCE = '''
"""A saturating law F = mu Q C1 tanh(C s / (mu Q C1)): Kalker's slope at small creepage,
the adhesion limit mu0 Q C1 at large creepage (no falling friction)."""
import math

from torsim import CreepageLaw


class TanhLaw(CreepageLaw):
    def __init__(self, patch, condition, contact):
        self.mu_q, self.stiffness = condition.mu0 * patch.load, patch.kalker_stiffness
        super().__init__(patch, contact.v_min)

    def creep_force(self, s, w, c1=1.0):
        return self.mu_q * c1 * math.tanh(self.stiffness * s / (self.mu_q * c1))

    def mu(self, w, c1=1.0):
        return self.mu_q * c1 / self.patch.load


from pydantic import BaseModel, Field


class HoldParams(BaseModel):
    torque: float = Field(10e3, ge=0, description="set value [Nm, wheel side]")


class Hold:
    """A fixed set value [Nm] from the controller's own parameter block."""

    state_names = ()

    def __init__(self, torque, sample_time):
        self.torque, self.sample_time = torque, sample_time

    def start(self, m, torque):
        pass

    def step(self, m):
        return self.torque

    def state(self):
        return ()


def hold_factory(vehicle, scenario, params):
    return Hold(params.torque, vehicle.control.sample_time)


HOLD = (hold_factory, HoldParams)  # a controller entry point: (factory, parameter model)
'''

PYPROJECT = f"""
[build-system]
requires = ["setuptools>=61", "wheel"]
build-backend = "setuptools.build_meta"

[project]
name = "torsim-tanh-law"
version = "0.1"

[project.entry-points."torsim.contact_laws"]
{PLUGIN_LAW} = "torsim_tanh_law:TanhLaw"

[project.entry-points."torsim.controllers"]
hold_plugin = "torsim_tanh_law:HOLD"
"""

CAMPAIGN = """
name = "{name}"
scenario = "adhesion_step"
metrics = ["summary", "events"]
[set]
"vehicle.contact.law" = "{law}"
"scenario.duration" = 0.35
[grid]
"scenario.adhesion_drop" = [0.3, 0.6]
"""


def campaign_file(folder: Path, name: str, law: str) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(CAMPAIGN.format(name=name, law=law))
    return path


@pytest.fixture(scope="module")
def plugin_python(tmp_path_factory) -> Path:
    """The python of a venv over this suite's in which the tiny plug-in package is installed
    (pip, without dependencies or build isolation: it takes seconds)."""
    root = tmp_path_factory.mktemp("plugin")
    package = root / "torsim-tanh-law"
    (package / "torsim_tanh_law").mkdir(parents=True)
    (package / "pyproject.toml").write_text(PYPROJECT)
    (package / "torsim_tanh_law" / "__init__.py").write_text(LAW_SOURCE)
    env = root / "venv"
    venv.EnvBuilder(system_site_packages=False, with_pip=False).create(env)
    python = env / "bin" / "python"
    purelib = subprocess.run(
        [python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    # this suite's site-packages (torsim installed editable, Dask, setuptools) as a site dir,
    # so that its own .pth files (the editable install) are processed too
    suite = site.getsitepackages()[0]
    (Path(purelib) / "suite.pth").write_text(f"import site; site.addsitedir({suite!r})\n")
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps"]
        + ["--no-build-isolation", "--no-index", str(package)],
        check=True,
        capture_output=True,
    )
    return python


def test_plugin_law_is_unknown_here_and_found_in_the_plugin_venv(plugin_python, tmp_path):
    """Control: the law is not built in (this suite's process refuses it); in the venv the
    entry point is found, loaded when the name is looked up, and not a script's law."""
    spec = load_campaign(str(campaign_file(tmp_path, "unknown", PLUGIN_LAW)))
    with pytest.raises(TorsimInputError, match=f"unknown contact law '{PLUGIN_LAW}'"):
        expand_cases(spec)
    code = textwrap.dedent(
        f"""
        import json, sys
        from torsim.model.contact import laws
        before = 'torsim_tanh_law' in sys.modules
        names = laws.contact_law_names()
        law = laws.check_law_name({PLUGIN_LAW!r})
        print(json.dumps([before, {PLUGIN_LAW!r} in names, 'torsim_tanh_law' in sys.modules,
                          laws.registered_in_script(law)]))
        """
    )
    out = subprocess.run([plugin_python, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == [False, True, True, False]


def test_plugin_law_reaches_pool_workers_and_dask_workers(plugin_python, tmp_path):
    """A 2-worker campaign (the command line, forked pool) and a run on a Dask cluster (worker
    processes started anew by the nanny) both use the plug-in law; every case is stored done."""
    db = tmp_path / "pool.db"
    spec = campaign_file(tmp_path, "plugin_pool", PLUGIN_LAW)
    cmd = [plugin_python, "-m", "torsim.cli.main", "campaign", "run", str(spec)]
    proc = subprocess.run(
        cmd + ["--db", str(db), "--workers", "2"], capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr
    dask_db = tmp_path / "dask.db"
    dask_spec = campaign_file(tmp_path, "plugin_dask", PLUGIN_LAW)
    code = textwrap.dedent(
        f"""
        from dask.distributed import LocalCluster
        from torsim import Store, load_campaign, run_campaign
        spec = load_campaign({str(dask_spec)!r})
        with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                          host="127.0.0.1", dashboard_address=None) as cluster:
            report = run_campaign(spec, Store({str(dask_db)!r}),
                                  scheduler=cluster.scheduler_address)
        print(report.done, report.failed)
        """
    )
    proc = subprocess.run([plugin_python, "-c", code], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[-2:] == ["2", "0"]
    sql = "select status, error from runs order by id"
    for path in (db, dask_db):
        runs = Store(str(path), create=False).query(sql)
        assert list(runs["status"]) == ["done", "done"], runs.to_dict("records")
    # a worker that did not find the law would have stored the case as failed ("unknown
    # contact law"); the stored definition names the plug-in
    stored = Store(str(db), create=False).campaign_spec("plugin_pool")
    assert stored["set"]["vehicle.contact.law"] == PLUGIN_LAW


def _script_law() -> type[CreepageLaw]:
    """The plug-in's law, defined in this process from the same source (not an entry point)."""
    namespace: dict = {}
    exec(LAW_SOURCE, namespace)  # the source the plug-in package is built from
    return namespace["TanhLaw"]


ScriptTanh = _script_law()


def test_law_registered_in_a_script_is_refused_for_two_workers(tmp_path):
    register_contact_law("tanh_script", ScriptTanh)
    try:
        spec = CampaignSpec.model_validate(
            {
                "name": "script_law",
                "scenario": "adhesion_step",
                "set": {"vehicle.contact.law": "tanh_script", "scenario.duration": 0.3},
                "grid": {"scenario.adhesion_drop": [0.3, 0.6]},
            }
        )
        store = Store(str(tmp_path / "t.db"))
        with pytest.raises(TorsimInputError) as info:
            run_campaign(spec, store, workers=2)
        message = str(info.value)
        assert "\n" not in message
        assert message.startswith("campaign: contact.law: the contact law 'tanh_script' is ")
        assert 'make it a plug-in (an entry point [project.entry-points."torsim.contact_laws"]' in (
            message
        )
        assert not store.has_campaign("script_law")  # refused before anything is stored
        with pytest.raises(TorsimInputError, match="the workers of the Dask cluster do not"):
            run_campaign(spec, store, scheduler="tcp://127.0.0.1:1")  # refused before connecting
        # in this process the law works: one worker runs the cases here
        report = run_campaign(spec, store, workers=1)
        assert (report.done, report.failed) == (2, 0)
    finally:
        _REGISTRY.pop("tanh_script", None)


def test_plugin_controller_with_its_parameter_block(plugin_python):
    """A controller entry point naming (factory, parameter model): a given block is validated
    and used; without a block the defaults apply when the controller is built, and a vehicle
    that does not name the plug-in is the same tree whether or not it was loaded."""
    code = textwrap.dedent(
        """
        import json
        import torsim
        from torsim.control.base import registered_in_script
        before = torsim.load_vehicle("br120").param_hash()
        scenario = torsim.load_scenario("adhesion_step", [("duration", 0.02)])
        m_set = []
        for block in ({"torque": 5e3}, None):  # as a vehicle file's [control.params.hold_plugin]
            tree = torsim.load_vehicle("br120").model_dump()
            tree["control"]["kind"] = "hold_plugin"
            if block is not None:
                tree["control"]["params"]["hold_plugin"] = block
            vehicle = torsim.Vehicle.model_validate(tree)
            result = torsim.Simulation(vehicle, scenario).run()
            m_set.append(float(result.data["m_set"].iloc[-1]))
        after = torsim.load_vehicle("br120").param_hash()
        print(json.dumps([before == after, m_set, registered_in_script("hold_plugin")]))
        """
    )
    out = subprocess.run([plugin_python, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    same_hash, m_set, in_script = json.loads(out.stdout)
    assert same_hash and m_set == [5e3, 10e3] and in_script is False
