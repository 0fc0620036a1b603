"""What every plant model offers: the offline stepping API the CAN node and the controller use.

A plant is stepped with the amplifier's pilot-current demand held constant over one control
period (zero-order hold, as the real amplifier holds the last CAN command); internally it
integrates at its own model rate (10 kHz by default) with a stiff-safe scheme.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol


@dataclass(frozen=True, slots=True)
class Measurement:
    """What the bench's sensors report (noisy, quantised), SI units."""

    t_s: float  # bench time since the start of the run (s)
    position_m: float  # LVDT main-spool position, noise + ADC quantisation applied (m)
    p_a_pa: float  # chamber A pressure (Pa)
    p_b_pa: float  # chamber B pressure (Pa)
    pilot_current_a: float  # measured pilot current (A)


@dataclass(frozen=True, slots=True)
class Truth:
    """Ground truth of the simulated bench; no controller may read it."""

    t_s: float
    position_m: float  # true main-spool position x_m (m)
    velocity_m_s: float  # true main-spool velocity (m/s)
    bristle_z_m: float  # LuGre bristle state z (m)
    friction_n: float  # LuGre friction force on the main spool F_f (N)
    drive_force_n: float  # force driving the main spool: actuator force or A_m·p_L (N)
    fs_pos_n: float  # current friction parameters (drift applied), positive direction
    fc_pos_n: float
    fs_neg_n: float  # negative direction, signed as in the paper's Table 1 (negative)
    fc_neg_n: float
    vs_pos_m_s: float
    vs_neg_m_s: float  # negative
    sigma0_n_m: float
    sigma1_n_s_m: float
    sigma2_n_s_m: float


class Plant(Protocol):
    """A valve bench model. ``step`` advances it; the other methods only read it."""

    def step(self, current_a: float, enable: bool, duration_s: float) -> None:
        """Advance by ``duration_s`` with the pilot-current demand held (A); enable=False → 0 A."""

    def measure(self) -> Measurement:
        """Sensor readings now (draws LVDT noise from the plant's own seeded generator)."""

    def truth(self) -> Truth:
        """Ground truth now."""
