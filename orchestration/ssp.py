"""Export a scenario as an SSP 1.0 package (System Structure and Parameterization).

No maintained Python library writes SSP (fmpy and libcosim only read it), so the
SystemStructure.ssd is written with the standard library against the SSP 1.0 schema
(the tests validate it with the XSD fmpy ships). The package holds:

- ``SystemStructure.ssd``: one ``ssd:Component`` per FMU with its connected connectors
  and an inline ``ssv:ParameterSet`` of the scenario's values (Real, Integer, Boolean:
  String values are the FMUs' start values, which every tool reads), the connections, the
  system's OpenModelica annotation (OMSimulator's fixed-step master) and the default
  experiment (with the Open Simulation Platform's fixed-step annotation);
- ``resources/<component>.fmu``: the FMUs, built with the scenario's values also baked
  in as start values, so a host that applies no parameters (fmpy's SSP runner cannot
  set String parameters) still runs the scenario.

SSP 1.0 has no timed events; a scenario with events is refused.
"""
from __future__ import annotations

import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from .build import BuildOptions, build_fmu
from .config.scenario import Scenario, ScenarioError
from .config.system import System, require_fixed_steps, require_fmi2
from .cosim.variables import value_text
from .files import atomic_write
from .run import prepare_system

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    # OMSimulator matches its annotations by this prefix, literally
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

SSV_TYPES = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "String": "String", "Enumeration": "Integer"}


def _q(tag: str) -> str:
    prefix, name = tag.split(":")
    return f"{{{NS[prefix]}}}{name}"


def export_ssp(scenario: Scenario, path: Path, run: str | None = None, fmu_dir: Path | None = None,
               standalone: bool = False) -> Path:
    """Write one run of ``scenario`` (``run``: its name; needed when the scenario has
    several) as an .ssp at ``path``; return the path. ``fmu_dir``: where the plain FMUs
    are built and found (default: a temporary folder); the packaged ones are built again
    with the values baked in, carrying their Python runtime if ``standalone``."""
    if scenario.events:
        raise ScenarioError(f"scenario {scenario.name} has timed events, which SSP 1.0 cannot express")
    require_fixed_steps(scenario, "export-ssp")
    spec = scenario.one_run(run)
    path = Path(path)
    if path.is_dir():
        raise ScenarioError(f"{path} is a folder; give the .ssp file to write")
    with tempfile.TemporaryDirectory(prefix="rijke_ssp_") as tmp:
        # FMUs built plain, to learn their variables
        system = prepare_system(scenario, spec, fmu_dir=fmu_dir if fmu_dir is not None else Path(tmp))
        require_fmi2(system, "export-ssp", "its array variables would need SSP 2.0 connectors, and the SSP "
                     "tools here read FMI 3.0 arrays as scalars (OMSimulator) or run FMI 2.0 only (fmpy)")
        fmus = dict(system.fmus)
        for name, comp in system.scenario.components.items():
            if comp.model is not None:  # built again with the values baked in
                defaults = tuple(sorted(system.values[name].items()))
                options = BuildOptions(**system.scenario.build_options, defaults=defaults, standalone=standalone)
                fmus[name] = build_fmu(comp.model, options, Path(tmp) / f"{name}.fmu")
        root = _ssd(system)

        def write(target: Path) -> None:
            with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as z:
                z.writestr("SystemStructure.ssd", ET.tostring(root, encoding="UTF-8", xml_declaration=True))
                for name, fmu in fmus.items():
                    entry = f"resources/{name}.fmu"
                    if Path(name).name != name:  # component names are checked names; never a path
                        raise ScenarioError(f"component {name!r} would be the archive entry {entry}")
                    z.write(fmu, entry)

        atomic_write(path, write)
    return path


def _openmodelica_annotation(system: ET.Element, step: float) -> None:
    """The system's kind as OMSimulator reads it (its CLI aborts without one): a
    weakly coupled system stepped by its fixed-step master at the scenario's step."""
    annotations = ET.SubElement(system, _q("ssd:Annotations"))
    annotation = ET.SubElement(annotations, _q("ssc:Annotation"), {"type": "org.openmodelica"})
    information = ET.SubElement(ET.SubElement(annotation, _q("oms:Annotations")), _q("oms:SimulationInformation"))
    ET.SubElement(information, _q("oms:FixedStepMaster"), {"description": "oms-ma", "stepSize": repr(step),
                                                            "relativeTolerance": "0.0001"})


def _ssd(resolved: System) -> ET.Element:
    scenario, connections = resolved.scenario, resolved.connections
    e = scenario.experiment
    root = ET.Element(_q("ssd:SystemStructureDescription"), {
        "version": "1.0", "name": scenario.name, "generationTool": "rijke-cosim",
    })
    system = ET.SubElement(root, _q("ssd:System"), {"name": scenario.name, "description": scenario.description})
    elements = ET.SubElement(system, _q("ssd:Elements"))
    used = {(c.source, c.output) for c in connections} | {(c.target, c.input) for c in connections}
    for name, model in resolved.models.items():
        component = ET.SubElement(elements, _q("ssd:Component"), {
            "name": name, "type": "application/x-fmu-sharedlibrary", "source": f"resources/{name}.fmu",
        })
        connectors = ET.SubElement(component, _q("ssd:Connectors"))
        for var_name, var in model.variables.items():
            if (name, var_name) in used:
                connector = ET.SubElement(connectors, _q("ssd:Connector"), {"name": var_name, "kind": var.causality})
                ET.SubElement(connector, _q(f"ssc:{SSV_TYPES[var.type]}"))
        if resolved.values[name]:
            bindings = ET.SubElement(component, _q("ssd:ParameterBindings"))
            binding = ET.SubElement(bindings, _q("ssd:ParameterBinding"))
            holder = ET.SubElement(binding, _q("ssd:ParameterValues"))
            pset = ET.SubElement(holder, _q("ssv:ParameterSet"), {"version": "1.0", "name": f"{name}_parameters"})
            params = ET.SubElement(pset, _q("ssv:Parameters"))
            for var_name, value in resolved.values[name].items():
                var = model.variables[var_name]
                if var.type == "String":  # baked into the FMU as its start value; OMSimulator reads no String binding
                    continue
                param = ET.SubElement(params, _q("ssv:Parameter"), {"name": var_name})
                ET.SubElement(param, _q(f"ssv:{SSV_TYPES[var.type]}"), {"value": value_text(var.type, value)})
    links = ET.SubElement(system, _q("ssd:Connections"))
    for c in connections:
        ET.SubElement(links, _q("ssd:Connection"), {
            "startElement": c.source, "startConnector": c.output, "endElement": c.target, "endConnector": c.input,
        })
    _openmodelica_annotation(system, e.step)
    experiment = ET.SubElement(root, _q("ssd:DefaultExperiment"), {
        "startTime": repr(e.start_time), "stopTime": repr(e.stop_time),
    })
    annotations = ET.SubElement(experiment, _q("ssd:Annotations"))
    annotation = ET.SubElement(annotations, _q("ssc:Annotation"), {"type": "com.opensimulationplatform"})
    algorithm = ET.SubElement(annotation, _q("osp:Algorithm"))
    ET.SubElement(algorithm, _q("osp:FixedStepAlgorithm"), {"baseStepSize": repr(e.step)})
    return root
