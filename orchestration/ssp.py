"""Export a scenario as an SSP 1.0 package (System Structure and Parameterization).

No maintained Python library writes SSP (fmpy and libcosim only read it), so the
SystemStructure.ssd is written with the standard library against the SSP 1.0 schema
(the tests validate it with the XSD fmpy ships). The package holds:

- ``SystemStructure.ssd``: one ``ssd:Component`` per FMU with its connected connectors
  and an inline ``ssv:ParameterSet`` of the scenario's values, the connections, and the
  default experiment (with the Open Simulation Platform's fixed-step annotation);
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

from fmpy import read_model_description

from .build import BuildOptions, build_fmu
from .master import connect, connect_by_name
from .scenario import Scenario, ScenarioError

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

SSV_TYPES = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "String": "String", "Enumeration": "Integer"}


def _q(tag: str) -> str:
    prefix, name = tag.split(":")
    return f"{{{NS[prefix]}}}{name}"


class _Variables:
    """Name-based view of a model description, enough to expand and type values."""

    def __init__(self, name: str, fmu: Path):
        self.name = name
        md = read_model_description(str(fmu))
        self.variables = {v.name: v for v in md.modelVariables}

    def names(self, causality: str) -> list[str]:
        return [n for n, v in self.variables.items() if v.causality == causality]

    def expand(self, name: str) -> list[str]:
        if name in self.variables:
            return [name]
        elements = sorted((n for n in self.variables if n.startswith(name + "[")),
                          key=lambda n: int(n[len(name) + 1:-1]))
        if not elements:
            raise ScenarioError(f"{self.name} has no variable {name!r}")
        return elements


def _scalar_values(comp: _Variables, values: dict) -> dict[str, object]:
    out = {}
    for name, value in values.items():
        names = comp.expand(name)
        vals = value if isinstance(value, (list, tuple)) else [value] * len(names)
        if len(vals) != len(names):
            raise ScenarioError(f"{comp.name}.{name} has {len(names)} elements, got {len(vals)} values")
        out.update(zip(names, vals))
    return out


def _literal(kind: str, value) -> str:
    if kind == "Boolean":
        return "true" if value else "false"
    if kind == "Real":
        return repr(float(value))
    if kind == "Integer":
        return str(int(value))
    return str(value)


def export_ssp(scenario: Scenario, path: Path) -> Path:
    """Write ``scenario`` (its first run) as an .ssp at ``path``; return the path."""
    if scenario.events:
        raise ScenarioError(f"scenario {scenario.name} has timed events, which SSP 1.0 cannot express")
    spec = scenario.run_specs()[0]
    scenario = scenario.with_values(spec.sets)
    path = Path(path)
    with tempfile.TemporaryDirectory(prefix="rijke_ssp_") as tmp:
        fmus, views, values = {}, {}, {}
        for name, comp in scenario.components.items():
            if comp.model is None:
                fmus[name] = comp.fmu
                views[name] = _Variables(name, comp.fmu)
                own = {k: v for k, v in scenario.shared_parameters().items() if _has(views[name], k)}
                values[name] = _scalar_values(views[name], own | comp.parameters)
                continue
            # first build to learn the variable names, then with the values baked in
            sizes = scenario.build_options
            plain = build_fmu(comp.model, BuildOptions(**sizes), Path(tmp) / f"plain_{name}.fmu")
            views[name] = _Variables(name, plain)
            own = {k: v for k, v in scenario.shared_parameters().items() if _has(views[name], k)}
            values[name] = _scalar_values(views[name], own | comp.parameters)
            defaults = tuple(sorted(values[name].items()))
            fmus[name] = build_fmu(comp.model, BuildOptions(**sizes, defaults=defaults), Path(tmp) / f"{name}.fmu")
        connections = _connections(scenario, views)
        root = _ssd(scenario, views, values, connections)
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_name(f".{path.name}.partial")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", ET.tostring(root, encoding="UTF-8", xml_declaration=True))
            for name, fmu in fmus.items():
                z.write(fmu, f"resources/{name}.fmu")
        partial.replace(path)
    return path


def _has(view: _Variables, name: str) -> bool:
    return name in view.variables or any(n.startswith(name + "[") for n in view.variables)


def _connections(scenario: Scenario, views: dict[str, _Variables]):
    conns = []
    for c in scenario.connections:
        if "by_name" in c:
            conns += connect_by_name(*c["by_name"], views)
        else:
            conns += connect(c["from"], c["to"], views)
    return conns


def _ssd(scenario: Scenario, views, values, connections) -> ET.Element:
    e = scenario.experiment
    root = ET.Element(_q("ssd:SystemStructureDescription"), {
        "version": "1.0", "name": scenario.name, "generationTool": "rijke-cosim",
    })
    system = ET.SubElement(root, _q("ssd:System"), {"name": scenario.name, "description": scenario.description})
    elements = ET.SubElement(system, _q("ssd:Elements"))
    used = {(c.source, c.output) for c in connections} | {(c.target, c.input) for c in connections}
    for name, view in views.items():
        component = ET.SubElement(elements, _q("ssd:Component"), {
            "name": name, "type": "application/x-fmu-sharedlibrary", "source": f"resources/{name}.fmu",
        })
        connectors = ET.SubElement(component, _q("ssd:Connectors"))
        for var_name, var in view.variables.items():
            if (name, var_name) in used:
                connector = ET.SubElement(connectors, _q("ssd:Connector"), {"name": var_name, "kind": var.causality})
                ET.SubElement(connector, _q(f"ssc:{SSV_TYPES[var.type]}"))
        if values[name]:
            bindings = ET.SubElement(component, _q("ssd:ParameterBindings"))
            binding = ET.SubElement(bindings, _q("ssd:ParameterBinding"))
            holder = ET.SubElement(binding, _q("ssd:ParameterValues"))
            pset = ET.SubElement(holder, _q("ssv:ParameterSet"), {"version": "1.0", "name": f"{name}_parameters"})
            params = ET.SubElement(pset, _q("ssv:Parameters"))
            for var_name, value in values[name].items():
                kind = SSV_TYPES[view.variables[var_name].type]
                param = ET.SubElement(params, _q("ssv:Parameter"), {"name": var_name})
                ET.SubElement(param, _q(f"ssv:{kind}"), {"value": _literal(kind, value)})
    links = ET.SubElement(system, _q("ssd:Connections"))
    for c in connections:
        ET.SubElement(links, _q("ssd:Connection"), {
            "startElement": c.source, "startConnector": c.output, "endElement": c.target, "endConnector": c.input,
        })
    experiment = ET.SubElement(root, _q("ssd:DefaultExperiment"), {
        "startTime": repr(e.start_time), "stopTime": repr(e.stop_time),
    })
    annotations = ET.SubElement(experiment, _q("ssd:Annotations"))
    annotation = ET.SubElement(annotations, _q("ssc:Annotation"), {"type": "com.opensimulationplatform"})
    algorithm = ET.SubElement(annotation, _q("osp:Algorithm"))
    ET.SubElement(algorithm, _q("osp:FixedStepAlgorithm"), {"baseStepSize": repr(e.step)})
    return root
