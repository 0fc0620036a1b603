"""BenchOrigin: the wall-clock time of bench time 0, set once, and the stamps it gives."""

from __future__ import annotations

import threading

from valvebench.daq import frames
from valvebench.daq.origin import BenchOrigin
from valvebench.daq.wire import BenchStatus, Time

WALL = 1_798_000_000 * 10**9  # ns since the epoch


def test_a_given_origin_stamps_bench_times():
    origin = BenchOrigin(WALL)
    assert origin.stamp(3_000_000_001) == Time(1_798_000_003, 1) and origin.ns == WALL


def test_the_first_stamp_sets_the_origin_once():
    now = iter([WALL + 5 * 10**9, WALL + 99 * 10**9])
    origin = BenchOrigin(clock=lambda: next(now))
    assert origin.ns is None
    assert origin.stamp(2 * 10**9).ns == WALL + 5 * 10**9  # bench time 2 s is now
    assert origin.ns == WALL + 3 * 10**9
    assert origin.stamp(4 * 10**9).ns == WALL + 7 * 10**9  # the clock is not read again


def test_threads_that_stamp_first_at_once_agree_on_one_origin():
    origin, barrier, got = BenchOrigin(), threading.Barrier(8), []

    def stamp(k: int) -> None:
        barrier.wait()
        got.append(origin.stamp(k * 1000).ns - k * 1000)

    threads = [threading.Thread(target=stamp, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert set(got) == {origin.ns}


def test_a_real_bench_sample_is_stamped_from_its_arrival_minus_its_bench_time():
    """The frames carry bench time only: the first sample sets the origin (its host time −
    its stamp), later samples keep it, whenever they are assembled."""
    assembler = frames.SampleAssembler()
    samples = []
    for k, t_s in enumerate((5.0, 5.001, 5.002)):
        for frame in (frames.spool_frame(1e-3, t_s),
                      frames.hydraulics_frame(2e6, 1e6, 0.1, k, BenchStatus.ENABLED)):
            sample = assembler.feed(*frames.decode(frame))
        samples.append(sample)
    first = samples[0]
    assert first.stamp_ns == 5 * 10**9 and first.stamp.ns == first.host_ns
    assert {s.stamp.ns - s.stamp_ns for s in samples} == {first.host_ns - 5 * 10**9}
    assert assembler.origin.ns == first.host_ns - 5 * 10**9
