"""FMU state: the slave's whole state as a dict of numpy values (every settable
variable, and the model's internal state once initialised), checked as a whole against
this FMU before anything is applied, and serialised as ``.npz`` (bit-exact, no pickle).
A state given back to the slave that saved it, as it saved it, needs no checks
(:class:`SavedState`): masters that roll back every step (step doubling, linearisation)
restore their own states far more often than anything else.
"""
from __future__ import annotations

import io
import weakref
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from .guard import SlaveError


def snapshot(model: str, initialized: bool, saved: Mapping[str, Any],
             internal_state: Callable[[], dict[str, np.ndarray]]) -> dict[str, Any]:
    """The state of a slave of class ``model``: the values of ``saved`` (name -> variable)
    and, if ``initialized``, copies of ``internal_state()``."""
    state: dict[str, Any] = {"model": model, "initialized": initialized}
    state.update({f"var:{name}": v.getter() for name, v in saved.items()})
    if initialized:
        state.update({f"internal:{k}": np.array(v, copy=True) for k, v in internal_state().items()})
    return state


class SavedState(dict):
    """A state as :func:`snapshot` made it, marked with the slave that saved it. The host
    holds it only as an opaque handle and cannot change it, so given back to that slave
    it is as it was made; a deserialised state is a plain dict, checked in full."""

    __slots__ = ("_owner",)

    def __init__(self, owner: object, entries: dict[str, Any]):
        super().__init__(entries)
        self._owner = weakref.ref(owner)

    def saved_by(self, slave: object) -> bool:
        return self._owner() is slave


def saved_by(state: object, slave: object) -> bool:
    """Whether ``state`` is a :class:`SavedState` that ``slave`` saved."""
    return isinstance(state, SavedState) and state.saved_by(slave)


def unpacked(state: Mapping[str, Any]) -> tuple[dict, dict, bool]:
    """(variable values, internal arrays, initialized) of a state as :func:`snapshot` made
    it (the parts :func:`checked` returns, without the checks)."""
    values = {k[4:]: v for k, v in state.items() if k.startswith("var:")}
    internal = {k[9:]: v for k, v in state.items() if k.startswith("internal:")}
    return values, internal, bool(state["initialized"])


def checked(state: Any, model: str, saved: Mapping[str, Any],
            shapes: Mapping[str, tuple[str, int]]) -> tuple[dict, dict, bool]:
    """(variable values, internal arrays, initialized) of a state, checked against a
    slave of class ``model`` with the variables ``saved`` (name -> variable), whose
    kinds and sizes ``shapes`` gives (name -> (kind, size)); SlaveError says what does
    not fit."""
    if not isinstance(state, dict) or not state:
        raise SlaveError("the FMU state is empty or unreadable (it was not saved successfully)")
    saved_model = str(np.asarray(state.get("model", "")))
    if saved_model != model:
        raise SlaveError(f"the state is one of {saved_model or 'an unknown model'}, not of {model}")
    names = {k[4:] for k in state if k.startswith("var:")}
    _require_same_names(saved.keys(), names, "the state does not fit this FMU")
    values = {name: _state_value(name, state[f"var:{name}"], *shapes[name]) for name in saved}
    internal = {k[9:]: np.asarray(v) for k, v in state.items() if k.startswith("internal:")}
    others = set(state) - {"model", "initialized"} - {f"var:{n}" for n in names} - {f"internal:{k}" for k in internal}
    if others:
        raise SlaveError(f"the state has entries this FMU does not know: {', '.join(sorted(others)[:5])}")
    initialized = bool(np.asarray(state.get("initialized", False)))
    if initialized != bool(internal):
        raise SlaveError("the state's model state is missing" if initialized else
                         "the state has a model state but says it was not initialised")
    return values, internal, initialized


def check_internal(template: Mapping[str, Any], internal: Mapping[str, np.ndarray],
                   variable_length: frozenset[str]) -> None:
    """The saved model state has the entries, shapes and kinds of the model's own
    (``template``); entries in ``variable_length`` may differ in length."""
    _require_same_names(template.keys(), internal.keys(), "the state's model state does not fit this FMU")
    for key, current in template.items():
        saved, current = np.asarray(internal[key]), np.asarray(current)
        fits = (saved.ndim == current.ndim) if key in variable_length else saved.shape == current.shape
        if not fits or saved.dtype.kind not in "biuf":
            raise SlaveError(f"the state's {key} is {saved.dtype} of shape {saved.shape}; this FMU "
                             f"keeps {current.dtype} of shape {current.shape} there")


def to_bytes(state: dict[str, Any]) -> bytes:
    """The state as ``.npz`` bytes; b"" (the binary's sign of failure) if it cannot be."""
    # numpy's .npz keeps every float bit for bit and loads without pickle
    try:
        buffer = io.BytesIO()
        arrays: dict[str, Any] = {k: np.asarray(v) for k, v in state.items()}
        np.savez(buffer, **arrays)
        return buffer.getvalue() if state else b""
    except BaseException:  # noqa: BLE001
        return b""


def from_bytes(data: bytes) -> dict[str, Any]:
    """The state in ``.npz`` bytes; {} (refused by :func:`checked`) if they are not one."""
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    except BaseException:  # noqa: BLE001
        return {}


def _require_same_names(expected, saved, what: str) -> None:
    """Raise SlaveError ``what: missing a, b; unknown c`` unless both name sets agree."""
    missing, unknown = sorted(set(expected) - set(saved)), sorted(set(saved) - set(expected))
    if missing or unknown:
        raise SlaveError(f"{what}: " + "; ".join(
            f"{label} {', '.join(names[:5])}{' ...' if len(names) > 5 else ''}"
            for label, names in (("missing", missing), ("unknown", unknown)) if names))


_PYTHON_TYPES = {"real": (float, int), "integer": (int,), "boolean": (bool, int), "string": (str,)}


def _state_value(name: str, value: Any, kind: str, size: int) -> Any:
    """A saved variable's value, checked to be one value of the variable's kind (a list
    of ``size`` of them for an FMI 3.0 array, size > 1)."""
    array = np.asarray(value)
    expected = (size,) if size > 1 else ()
    if array.shape != expected:
        raise SlaveError(f"the state's value of {name} has shape {array.shape}, not {expected or 'a scalar'}")
    items = array.tolist() if size > 1 else [array.item()]
    for item in items:
        if not isinstance(item, _PYTHON_TYPES[kind]) or (kind != "boolean" and isinstance(item, bool)):
            raise SlaveError(f"the state's value of {name} is {item!r}, not a {kind} value")
    return items if size > 1 else items[0]
