"""Process settings for the real-time services."""

from __future__ import annotations

import gc

from daq.realtime import freeze_startup_heap


def test_freeze_startup_heap_puts_every_object_alive_out_of_the_collectors_reach():
    made_at_start = [[i] for i in range(1000)]
    frozen = gc.get_freeze_count()
    try:
        freeze_startup_heap()
        in_reach = {id(obj) for obj in gc.get_objects()}
        assert gc.get_freeze_count() >= frozen + len(made_at_start)
        assert not any(id(obj) in in_reach for obj in made_at_start)
    finally:
        gc.unfreeze()  # leave the collector as the other tests expect it


def test_the_daq_freezes_the_heap_once_its_threads_run(monkeypatch, channel):
    import threading

    from daq import cli, service_cli

    from ..conftest import free_port

    stop, running_at_freeze = threading.Event(), []

    def freeze() -> None:
        running_at_freeze.extend(t.name for t in threading.enumerate())
        stop.set()

    monkeypatch.setattr(service_cli, "tune_for_realtime", lambda: None)
    monkeypatch.setattr(service_cli, "stop_on_signals", lambda: stop)
    monkeypatch.setattr(service_cli, "freeze_startup_heap", freeze)
    assert cli.main(["daq", "--channel", channel, "--listen",
                     f"tcp/127.0.0.1:{free_port()}"]) == 0
    assert {"sim-bench", "daq-acquisition", "daq-watchdog"} <= set(running_at_freeze)
