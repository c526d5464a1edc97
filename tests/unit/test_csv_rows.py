"""The CSV text of a run's rows (orchestration/csv_rows.py), against Python's own float
parser and repr and against fmpy's CSV writer and reader."""
from __future__ import annotations

import numpy as np
from fmpy.util import write_csv
from helpers.fmu_helpers import same_csv_table

from rijke_cosim.orchestration.csv_rows import RowWriter, format_rows, write_table
from rijke_cosim.orchestration.results import numeric


def significant_digits(text: str) -> int:
    mantissa = text.lower().lstrip("-").split("e")[0].replace(".", "")
    return len(mantissa.strip("0")) or 1


def test_every_double_reads_back_to_its_bits_in_no_more_digits_than_repr():
    rng = np.random.default_rng(7)
    bits = rng.integers(0, 2**64, size=60_000, dtype=np.uint64, endpoint=False)
    values = bits.view(np.float64)
    values = np.concatenate([values[np.isfinite(values)], [0.0, -0.0, 5e-324, 2.2250738585072014e-308,
                                                           1.7976931348623157e308, 1e-5, 1e16, 0.1]])
    block = values.reshape(-1, 1)
    lines = format_rows(np.zeros(len(values)), block, []).decode().splitlines()
    texts = [line.split(",")[1] for line in lines]
    back = np.array([float(t) for t in texts])
    assert np.array_equal(back.view(np.uint64), values.view(np.uint64))  # -0.0 keeps its sign
    assert all(significant_digits(t) <= significant_digits(repr(float(v))) for t, v in zip(texts, values, strict=True))


def test_integral_columns_are_integers_and_a_block_with_nan_or_inf_is_still_read_back():
    times = np.array([0.0, 0.5, 1.0])
    block = np.array([[1.5, 3.0, 1.0], [np.nan, 4.0, 0.0], [np.inf, -2.0, 1.0]])
    text = format_rows(times, block, [1, 2]).decode()
    assert text.splitlines() == ["0.0,1.5,3,1", "0.5,nan,4,0", "1.0,inf,-2,1"]
    finite = format_rows(times[:1], block[:1], [1, 2]).decode()
    assert finite == "0.0,1.5,3,1\n"
    assert format_rows(np.zeros(0), np.zeros((0, 3)), []) == b""


def test_a_whole_table_reads_back_as_fmpys_writer_writes_it(tmp_path):
    rng = np.random.default_rng(3)
    rows = np.zeros(50, dtype=[("time", np.float64), ("a", np.float64), ("n", np.int32), ("on", np.bool_),
                               ("b[1]", np.float64)])
    rows["time"] = np.arange(50) * 0.01
    rows["a"] = rng.standard_normal(50) * 10.0 ** rng.integers(-300, 300, 50)
    rows["n"] = rng.integers(-1000, 1000, 50)
    rows["on"] = rng.integers(0, 2, 50).astype(bool)
    rows["b[1]"] = rng.standard_normal(50)
    rows["b[1]"][7] = -np.inf
    write_table(tmp_path / "ours.csv", rows)
    write_csv(str(tmp_path / "fmpy.csv"), numeric(rows))
    assert same_csv_table(tmp_path / "ours.csv", tmp_path / "fmpy.csv")


def test_a_row_writer_writes_the_header_then_every_block(tmp_path):
    path = tmp_path / "r.csv"
    writer = RowWriter(path, ["time", "x"], [])
    writer.write(np.array([0.0, 0.1]), np.array([[1.0], [2.0]]))
    writer.write(np.array([0.2]), np.array([[3.0]]))
    writer.close()
    assert path.read_text() == '"time","x"\n0.0,1.0\n0.1,2.0\n0.2,3.0\n'
