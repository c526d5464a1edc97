"""The plant FMU alone, simulated by fmpy's own single-FMU driver (no controller)."""
from __future__ import annotations

from pathlib import Path

import fmpy
from fmpy.util import write_csv

from .build import BuildOptions, ensure_fmu
from .plots import plot_modes


class FmuMessages:
    """An fmpy logger callback that keeps the FMU's messages (and prints errors)."""

    def __init__(self):
        self.messages: list[tuple[int, str]] = []

    def __call__(self, component, instance_name, status, category, message):
        text = message.decode(errors="replace") if isinstance(message, bytes) else str(message)
        self.messages.append((int(status), text))

    def last_error(self) -> str | None:
        errors = [m for s, m in self.messages if s >= 3]
        return errors[-1] if errors else None


def simulate_open_loop(
    options: BuildOptions,
    variant: str = "expanded",
    stop_time: float = 50.0,
    step: float = 0.01,
    out_dir: Path = Path("results/open_loop"),
    fmu_dir: Path | None = None,
) -> list[Path]:
    """Simulate RijkePlant.fmu with zero actuation; write <out>/open_loop.csv and .png."""
    if not (step > 0 and stop_time > step):
        raise ValueError(f"need 0 < step < stop_time, got step={step!r}, stop_time={stop_time!r}")
    fmu = ensure_fmu("RijkePlant", options, None if fmu_dir is None else Path(fmu_dir) / "RijkePlant.fmu")
    messages = FmuMessages()
    try:
        result = fmpy.simulate_fmu(
            str(fmu), stop_time=stop_time, output_interval=step,
            start_values={"heat_release": variant}, debug_logging=True, logger=messages,
        )
    except Exception as exc:
        reason = messages.last_error() or str(exc)
        raise RuntimeError(f"RijkePlant: {reason}") from exc
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv = out_dir / "open_loop.csv"
    write_csv(str(csv), result)
    png = plot_modes(result, out_dir / "open_loop_modes.png",
                     f"Open loop, {variant} plant, N = {options.modes}")
    return [csv, png]
