"""A generic FMI 2.0 and 3.0 co-simulation core: no model of this project is named here.

The layers, from the bottom (each module imports only those above it in this list):

- ``errors``: one base class for every user-facing error, carrying its exit code;
- ``variables``: a component's variables from its model description (no instance);
- ``fmu``: one FMU instance through fmpy, addressed by variable name, with preallocated
  channels for the hot loop: a version-neutral base with the FMI 2.0 and FMI 3.0
  components as siblings (``open_component`` picks); ``pool``: instances reset and
  reused between runs;
- ``structure``: the system structure: connections, their checks, the stepping and
  initialisation orders;
- ``links``: the exchanges a structure implies, between instantiated components;
- ``algorithms``: how the components step (Gauss-Seidel, Jacobi), each owning its links;
- ``master``: instantiated components + structure + algorithm: initialise, step, free;
- ``execution``: the loop, with observers (who watch) and manipulators (who change
  inputs) kept apart from it, and how a run ended;
- ``observers``, ``manipulators``, ``interrupts`` (Ctrl-C as a flag), ``result``.

The execution depends on the system structure, never the reverse.
"""
