"""The delay history's bookkeeping, case by case (the interpolation's order is in
test_integrator.py): appends only forward, discards keep what later queries need, queries
at the edges, rollback past a compaction, and a buffer that stays bounded."""
import pytest

from rijke_cosim.plant import DelayHistory


def history(times):
    h = DelayHistory(times[0], 10.0 * times[0], 1.0)
    for t in times[1:]:
        h.append(t, 10.0 * t, 1.0)
    return h


def test_an_append_must_move_forward_and_says_where_it_stands():
    h = history([0.0, 1.0, 2.0])
    for t in (2.0, 1.5):
        with pytest.raises(ValueError) as refused:
            h.append(t, 0.0, 0.0)
        assert str(refused.value) == f"history time {t!r} is not after the last sample 2.0"
    assert len(h) == 3 and h.value(2.0) == 20.0


def test_discarding_keeps_the_samples_later_queries_need():
    h = history([0.0, 1.0, 2.0, 3.0, 4.0])
    h.discard_before(1.0)  # a sample at the time itself is kept, the one before it goes
    assert len(h) == 4 and h.value(1.0) == 10.0
    h.discard_before(2.5)  # the sample before 2.5 stays: 2.5 lies between 2 and 3
    assert len(h) == 3 and h.value(2.5) == pytest.approx(25.0)
    h.discard_before(100.0)  # never the last one
    assert len(h) == 1 and h.value(4.0) == 40.0


def test_queries_at_and_beyond_the_edges():
    h = history([0.0, 1.0, 2.0, 3.0])
    assert h.value(-5.0) == 0.0  # before the start: the history is constant
    h.discard_before(1.5)
    assert h.value(1.0) == 10.0  # the oldest sample kept, exactly
    with pytest.raises(ValueError) as gone:
        h.value(0.5)
    assert str(gone.value) == "history no longer holds time 0.5 (oldest 1.0)"
    with pytest.raises(ValueError) as ahead:
        h.value(3.5)
    assert str(ahead.value) == "history does not reach time 3.5 yet (newest 3.0)"
    assert h.value(3.0) == 30.0


def test_rollback_undoes_appends_and_discards_also_across_a_compaction():
    h = history([float(t) for t in range(5)])
    mark = h.checkpoint()
    for t in range(5, 2000):  # a sliding window: the lists are compacted on the way
        h.append(float(t), 10.0 * t, 1.0)
        h.discard_before(t - 2.0)
    assert len(h) == 3
    h.rollback(mark)
    assert len(h) == 5 and [h.value(float(t)) for t in range(5)] == [10.0 * t for t in range(5)]
    h.append(5.0, -1.0, 0.0)  # writing on after the rollback: the new sample, not the undone one
    assert h.value(5.0) == -1.0


def test_a_sliding_window_keeps_the_buffer_bounded():
    h = history([0.0])
    for t in range(1, 20000):
        h.append(float(t), 10.0 * t, 1.0)
        h.discard_before(t - 5.0)
    assert len(h) == 6
    assert len(h._t) < 600  # discarded samples are dropped from the lists now and then (every ~256)


def test_a_saved_history_is_checked_before_it_is_used():
    good = history([0.0, 1.0, 2.0]).to_arrays()
    back = DelayHistory.from_arrays(good)
    assert [back.value(t) for t in (0.0, 1.5, 2.0)] == [history([0.0, 1.0, 2.0]).value(t) for t in (0.0, 1.5, 2.0)]
    single = DelayHistory.from_arrays({**good, "t": good["t"][:1], "v": good["v"][:1], "dv": good["dv"][:1]})
    assert len(single) == 1  # one sample is a history (the start)
    shapes = "delay history: t, v, dv must be 1-D of one length >= 1; got "
    for change, message in (
        ({"t": good["t"][:2]}, shapes + "(2,), (3,), (3,)"),
        ({"t": good["t"].reshape(3, 1), "v": good["v"].reshape(3, 1), "dv": good["dv"].reshape(3, 1)},
         shapes + "(3, 1), (3, 1), (3, 1)"),
        ({"t": good["t"][:0], "v": good["v"][:0], "dv": good["dv"][:0]}, shapes + "(0,), (0,), (0,)"),
        ({"t": good["t"][::-1].copy()}, "delay history: t must increase and every value be finite"),
        ({"v": good["v"] * float("nan")}, "delay history: t must increase and every value be finite"),
        ({"dv": good["dv"] * float("inf")}, "delay history: t must increase and every value be finite"),
    ):
        with pytest.raises(ValueError) as refused:
            DelayHistory.from_arrays({**good, **change})
        assert str(refused.value) == message


def test_a_cubic_signal_is_interpolated_exactly_and_several_points_at_once_as_one_by_one():
    """Hermite interpolation reproduces a cubic (independent truth: the polynomial itself),
    on unequal intervals; values() walks forward through several intervals as value()
    finds each point alone, and a rollback takes the intervals' cubics back too."""
    signal, slope = (lambda t: t**3 - 2 * t**2 + 0.5 * t - 1), (lambda t: 3 * t**2 - 4 * t + 0.5)
    times = [0.0, 0.3, 0.45, 1.0, 1.7, 1.75, 2.5]
    h = DelayHistory(times[0], signal(times[0]), slope(times[0]))
    for t in times[1:]:
        h.append(t, signal(t), slope(t))
    queries = [0.1, 0.2, 0.3, 0.31, 0.9, 1.72, 1.74, 2.4, 2.5]
    assert h.values(queries) == pytest.approx([signal(s) for s in queries], abs=1e-13)
    assert h.values(queries) == [h.value(s) for s in queries]
    mark = h.checkpoint()
    h.append(3.0, 100.0, -50.0)  # not the cubic: the last interval's polynomial changes
    assert h.value(2.75) != pytest.approx(signal(2.75))
    h.rollback(mark)
    h.append(3.0, signal(3.0), slope(3.0))  # written over what the rollback undid
    assert h.value(2.75) == pytest.approx(signal(2.75), abs=1e-13)
