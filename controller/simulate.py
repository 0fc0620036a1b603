"""Offline runs: the simulated bench (through the daq's own frame and command path) and a
controller loop in one process, no zenoh; the result is the run's tables, as recorded."""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from daq.config import BenchConfig
from daq.sim.api import Plant
from daq.sim.offline import OfflineBench
from daq.wire import AmplifierCommand, BenchSample, ControllerState, SimTruth

from controller.loop import ControlLoop


@dataclass
class RunTables:
    """One run's messages as DataFrames with the wire field names."""

    sample: pd.DataFrame
    state: pd.DataFrame
    command: pd.DataFrame
    truth: pd.DataFrame


def run_offline(loop: ControlLoop, plant: Plant, bench_cfg: BenchConfig) -> RunTables:
    """Step bench and loop until the loop's profile is over."""
    bench = OfflineBench(plant, bench_cfg)
    samples, states, commands, truths = [], [], [], []
    while not loop.finished:
        sample = bench.sample
        samples.append(sample)
        truths.append(bench.truth())
        command, state = loop.answer(sample)
        commands.append(command)
        if state is not None:
            states.append(state)
        bench.command(command)
    return RunTables(_frame(samples, BenchSample), _frame(states, ControllerState),
                     _frame(commands, AmplifierCommand), _frame(truths, SimTruth))


def _frame(rows: list, cls: type) -> pd.DataFrame:
    return pd.DataFrame.from_records(rows, columns=list(cls._fields))
