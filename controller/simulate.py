"""Offline runs: the simulated bench (through the daq's own frame and command path) and a
controller loop in one process, no zenoh; the result is the run's tables, and optionally an
MCAP archive laid out as the recorder writes one (log time = the run's origin + bench time,
which is each stamped message's ``stamp``)."""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from valvebench.daq.config import BenchConfig
from valvebench.daq.recorder.writer import ArchiveWriter
from valvebench.daq.sim.api import Plant
from valvebench.daq.sim.offline import OfflineBench
from valvebench.daq.wire import COMMAND, SAMPLE, STATE, TRUTH, BenchKeys, Codec

from valvebench.controller.errors import BenchTrip, LoopFailure
from valvebench.controller.loop import ControlLoop


@dataclass
class RunTables:
    """One run's messages as DataFrames with the wire field names (a nested field's members as
    columns of their own: ``stamp.sec``, ``stamp.nanosec``, as the archive reader gives them)."""

    sample: pd.DataFrame
    state: pd.DataFrame
    command: pd.DataFrame
    truth: pd.DataFrame


def run_offline(loop: ControlLoop, plant: Plant, bench_cfg: BenchConfig,
                writer: ArchiveWriter | None = None) -> RunTables:
    """Step bench and loop until the loop's profile is over (recording into ``writer``); the
    messages are stamped with the writer's origin when it has one (else: now is bench time 0).
    :class:`BenchTrip` if the bench's gate trips, :class:`LoopFailure` if the loop fails (what
    was recorded until then stays in ``writer``)."""
    origin_ns = writer.run_clock.origin_ns if writer is not None else None
    bench = OfflineBench(plant, bench_cfg, origin_ns)
    samples, states, commands, truths = [], [], [], []
    record = _recorder(writer, BenchKeys(bench_cfg.bench_id))
    while not loop.finished:
        sample, truth = bench.sample, bench.truth()
        samples.append(sample)
        truths.append(truth)
        answer = loop.answer(sample)
        if answer is None:  # the offline bench moves on with every command
            raise RuntimeError(f"the loop did not answer sample {sample.seq}")
        command, state = answer
        commands.append(command)
        record(sample, truth, command, state)
        if state is not None:
            states.append(state)
        bench.command(command)
        if bench.trip is not None:
            raise BenchTrip(f"{loop.cfg.law.name}: the bench tripped at {bench.trip}")
    if loop.failure:
        raise LoopFailure(loop.failure)
    return RunTables(_frame(samples, SAMPLE), _frame(states, STATE), _frame(commands, COMMAND),
                     _frame(truths, TRUTH))


def _recorder(writer: ArchiveWriter | None, keys: BenchKeys):
    """A function writing one period's messages, as the recorder would have stored them."""
    def record(sample, truth, command, state) -> None:
        if writer is None:
            return
        writer.write_message(keys.truth, TRUTH, truth)
        writer.write_message(keys.sample, SAMPLE, sample)
        writer.write_message(keys.command, COMMAND, command)  # at the bench's now
        if state is not None:
            writer.write_message(keys.state, STATE, state)
    return record


def _frame(rows: list, codec: Codec) -> pd.DataFrame:
    return pd.DataFrame.from_records([codec.flat(r) for r in rows], columns=list(codec.columns))
