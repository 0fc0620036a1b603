"""valvebench acquisition: the CAN bus ⇄ zenoh service, the wire contract, the simulated bench."""

__version__ = "0.1.0"
