"""The examples of the README and of the documentation's pages work as printed: their
Python blocks run, in order (the README, then the pages in the site's order), in a fresh
folder (after the `rijke-cosim build` and `export-ssp` they rely on), and so do their
fmpy, export-fmu, fmusim and OMSimulator command lines, with `.venv/bin/` standing for
this environment."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy.util import read_csv
from helpers import paths
from helpers.fmu_helpers import read_fmpy_csv

pytestmark = pytest.mark.slow  # every example of the README and the pages

ROOT = paths.ROOT
BIN = Path(sys.executable).parent


def pages() -> list[Path]:
    """The README, then every page of the site in the order of mkdocs.yml's nav."""
    nav = re.findall(r"^\s*-\s*[^:\n]+:\s*(\S+\.md)\s*$", (ROOT / "mkdocs.yml").read_text(), re.M)
    return [ROOT / "README.md", *(ROOT / "docs" / page for page in nav)]


def blocks(language: str) -> list[str]:
    return [block for page in pages() for block in re.findall(rf"```{language}\n(.*?)```", page.read_text(), re.S)]


def the_block(text: str, start: bool = False) -> str:
    """The one shell block that has (or, with ``start``, begins with) ``text``."""
    found = [b for b in blocks("sh") if (b.startswith(text) if start else text in b)]
    assert len(found) == 1, f"{len(found)} shell blocks with {text!r} in the README and the pages"
    return found[0]


def test_every_page_of_the_site_is_read():
    assert len(pages()) >= 12 and all(page.is_file() for page in pages())


def commands(block: str) -> list[str]:
    """The commands of a shell block: continuation lines joined, comments dropped."""
    text = re.sub(r"\\\n\s*", " ", block)
    return [line.split("  #")[0].strip() for line in text.splitlines() if line.strip() and not line.startswith("#")]


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A fresh working folder with the FMUs built and case1 exported, as the README says."""
    here = tmp_path_factory.mktemp("readme")
    for args in (["export-ssp", "case1", "-o", "case1.ssp"],):
        subprocess.run([str(BIN / "rijke-cosim"), *args], cwd=here, check=True, capture_output=True)
    return here


def test_the_python_blocks_run_as_printed(folder, monkeypatch, capsys):
    monkeypatch.chdir(folder)
    python = blocks("python")
    assert len(python) >= 3
    for block in python:
        exec(compile(block, "README.md", "exec"), {"__name__": "__readme__"})
    out = capsys.readouterr().out
    assert "libcosim: eta[1](50) =" in out and "fmpy: eta[1](50) =" in out
    assert (folder / "results" / "case2_kings" / "case2.csv").is_file()


def test_the_fmpy_command_lines_write_what_they_say(folder):
    block = the_block("--start-values heat_release expanded")
    for command in commands(block):
        subprocess.run(command.replace(".venv/bin/", f"{BIN}/"), shell=True, cwd=folder, check=True,
                       capture_output=True)
    kings, expanded = read_csv(str(folder / "plant.csv")), read_csv(str(folder / "expanded.csv"))
    assert len(kings) == len(expanded) == 5001  # the DefaultExperiment: 0 to 50 at 0.01
    assert expanded["acoustic_energy"][-1] > 1e6 * expanded["acoustic_energy"][0]
    assert kings["acoustic_energy"][-1000:].max() < 50


def test_the_closed_loop_fmu_runs_from_fmpys_command_line(folder):
    block = the_block("export-fmu case1 -o case1.fmu")
    for command in commands(block):
        subprocess.run(command.replace(".venv/bin/", f"{BIN}/"), shell=True, cwd=folder, check=True,
                       capture_output=True)
    columns = read_fmpy_csv(folder / "closed_loop.csv")  # fmpy writes the Boolean output as True/False
    eta = [abs(columns[f"plant.eta[{j}]"][-1]) for j in (1, 2)]
    assert len(columns["time"]) == 5001 and max(eta) < 1e-3  # to t = 50, and Case 1 has settled


def test_the_fmusim_command_line_runs_in_an_empty_environment(folder, fmusim):
    fmusim_blocks = [b for b in blocks("sh") if " fmusim " in b]  # the README's and the page's
    assert len(fmusim_blocks) >= 2
    for block in fmusim_blocks:
        for command in commands(block):
            subprocess.run(command.replace(".venv/bin/", f"{BIN}/").replace(" fmusim ", f" {fmusim} "),
                           shell=True, cwd=folder, check=True, capture_output=True)
        assert len(read_csv(str(folder / "plant.csv"))) == 5001  # fmusim's, the block's last command
        (folder / "plant.csv").unlink()


def test_the_event_alignment_example_warns_as_printed(folder):
    block = the_block("--step 0.03")
    [command] = commands(block)
    [printed] = [line.removeprefix("# ") for line in block.splitlines() if line.startswith("# rijke-cosim:")]
    done = subprocess.run(command.replace(".venv/bin/", f"{BIN}/"), shell=True, cwd=folder, capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stderr
    assert printed.removesuffix(", ...") in done.stderr
    summary = (folder / "results" / "case2_h003" / "case2.json").read_text()
    assert '"acts_at": 10.02' in summary and '"ends_at": 11.01' in summary


def test_the_omsimulator_command_line_runs_the_exported_ssp(folder, omsimulator):
    block = the_block("OMSimulator ", start=True)
    [command] = commands(block)
    done = subprocess.run(command.replace("OMSimulator ", f"{omsimulator} ", 1), shell=True, cwd=folder,
                          capture_output=True, text=True, env={"PATH": "/usr/bin:/bin"}, timeout=600)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert "info:    0 errors" in done.stdout + done.stderr
    assert len((folder / "case1_oms.csv").read_text().splitlines()) > 5000
