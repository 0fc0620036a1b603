"""Bench sensors: LVDT (eq. 8) and chamber pressure transducers, with noise and an ADC.

Reading = true value + Gaussian noise (the plant's seeded generator) → saturation at the ADC
range → quantisation to the ADC's LSB. Each reading draws one noise sample, so the plant's
``measure()`` is meant to be called once per control period (the bench samples once per
period). Noise is drawn from the generator in blocks, which keeps a fixed seed deterministic.
"""

from __future__ import annotations

import numpy as np

from .params import Sensor

_BLOCK = 4096


def quantise(value: float, lsb: float, lo_code: int, hi_code: int) -> float:
    """``value`` rounded to a multiple of ``lsb``, the code clipped to [lo_code, hi_code]."""
    code = round(value / lsb)
    return min(hi_code, max(lo_code, code)) * lsb


class Sensors:
    """LVDT spanning ±range (bipolar ADC) and pressure spanning [0, range] (unipolar ADC)."""

    def __init__(self, cfg: Sensor, seed: int) -> None:
        self.cfg = cfg
        self._rng = np.random.default_rng(seed)
        self._noise: list[float] = []
        self._k = 0
        self.lvdt_lsb_m = 2.0 * cfg.lvdt_range_m / 2**cfg.lvdt_bits
        self._lvdt_codes = (-(2 ** (cfg.lvdt_bits - 1)), 2 ** (cfg.lvdt_bits - 1) - 1)
        self.pressure_lsb_pa = cfg.pressure_range_pa / 2**cfg.pressure_bits
        self._p_codes = (0, 2**cfg.pressure_bits - 1)

    def _normal(self) -> float:
        if self._k >= len(self._noise):
            self._noise = self._rng.standard_normal(_BLOCK).tolist()
            self._k = 0
        self._k += 1
        return self._noise[self._k - 1]

    def read(self, x_m: float, p_a_pa: float, p_b_pa: float) -> tuple[float, float, float]:
        """(position, p_A, p_B) readings in one call (three noise draws), the fast path."""
        if self._k + 3 > len(self._noise):
            self._noise = self._rng.standard_normal(_BLOCK).tolist()
            self._k = 0
        k, n, c = self._k, self._noise, self.cfg
        self._k = k + 3
        lsb, (lo, hi) = self.lvdt_lsb_m, self._lvdt_codes
        x = min(hi, max(lo, round((x_m + c.lvdt_noise_m * n[k]) / lsb))) * lsb
        lsb, hi = self.pressure_lsb_pa, self._p_codes[1]
        p_a = min(hi, max(0, round((p_a_pa + c.pressure_noise_pa * n[k + 1]) / lsb))) * lsb
        p_b = min(hi, max(0, round((p_b_pa + c.pressure_noise_pa * n[k + 2]) / lsb))) * lsb
        return x, p_a, p_b

    def position(self, x_m: float) -> float:
        """LVDT reading of the true position ``x_m`` (m)."""
        y = x_m + self.cfg.lvdt_noise_m * self._normal()
        return quantise(y, self.lvdt_lsb_m, *self._lvdt_codes)

    def pressure(self, p_pa: float) -> float:
        """Pressure transducer reading of the true pressure ``p_pa`` (Pa)."""
        y = p_pa + self.cfg.pressure_noise_pa * self._normal()
        return quantise(y, self.pressure_lsb_pa, *self._p_codes)
