"""Result plots (matplotlib, headless): structured arrays with a 'time' field in, PNG out."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _columns(result: np.ndarray, prefix: str) -> list[str]:
    return [n for n in result.dtype.names if n.startswith(prefix)]


def plot_modes(result: np.ndarray, path: Path, title: str, prefix: str = "eta[") -> Path:
    """eta_j(t) for every mode column whose name starts with ``prefix``; one PNG."""
    fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
    for name in _columns(result, prefix):
        ax.plot(result["time"], result[name], label=name, lw=1.0)
    ax.set_xlabel("time t [-]")
    ax.set_ylabel("modal amplitude [-]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)
