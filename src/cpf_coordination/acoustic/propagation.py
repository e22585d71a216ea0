"""Acoustic propagation: sound speed, the arrival of a frame at a moving receiver, and the
passive sonar equation (spreading, absorption, ambient noise, SNR).

Formulas and their sources: docs/acoustic.md, "Propagation" and "SNR"; Mackenzie (1981) for
the sound speed, Thorp (1967) for absorption, the Wenz-curve model of Coates (1989) as given by
Stojanovic (2007) for the ambient noise. Plain float arithmetic throughout (no numpy per
element), so every runner computes the same bits.
"""
from __future__ import annotations

import math

__all__ = ["mackenzie_sound_speed", "arrival_delay", "thorp_absorption", "transmission_loss",
           "noise_spectrum_db", "band_noise_db", "MACKENZIE_RANGE"]

# ranges of validity of Mackenzie (1981): temperature (deg C), salinity (ppt), depth (m)
MACKENZIE_RANGE = {"temperature": (2.0, 30.0), "salinity": (25.0, 40.0), "depth": (0.0, 8000.0)}


def mackenzie_sound_speed(temperature: float, salinity: float, depth: float) -> float:
    """Speed of sound in sea water (m/s), K. V. Mackenzie, "Nine-term equation for sound speed
    in the oceans", J. Acoust. Soc. Am. 70(3), 807-812 (1981). T in deg C, S in ppt, D in m."""
    t, s, d = temperature, salinity - 35.0, depth
    return (1448.96 + 4.591 * t - 5.304e-2 * t * t + 2.374e-4 * t ** 3 + 1.340 * s
            + 1.630e-2 * d + 1.675e-7 * d * d - 1.025e-2 * t * s - 7.139e-13 * t * d ** 3)


def arrival_delay(offset: tuple[float, float, float], velocity: tuple[float, float, float],
                  c: float) -> float:
    """Time u >= 0 for a wavefront leaving a point at time 0 to reach a receiver at `offset`
    from it at time 0 that moves with constant `velocity`: the root of |offset + v u| = c u
    (docs/acoustic.md, eq. (A1)), in the form without cancellation. inf when |v| >= c or the
    inputs are not finite."""
    dx, dy, dz = offset
    vx, vy, vz = velocity
    a = vx * vx + vy * vy + vz * vz - c * c
    b = 2.0 * (dx * vx + dy * vy + dz * vz)
    q = dx * dx + dy * dy + dz * dz
    if not (a < 0.0 and math.isfinite(b) and math.isfinite(q)):
        return math.inf
    root = math.sqrt(b * b - 4.0 * a * q)
    if b > 0.0:
        return (b + root) / (-2.0 * a)
    return 2.0 * q / (root - b) if root - b > 0.0 else 0.0


def thorp_absorption(f_khz: float) -> float:
    """Absorption coefficient (dB/km) at f kHz, Thorp's formula (W. H. Thorp, "Analytic
    description of the low-frequency attenuation coefficient", J. Acoust. Soc. Am. 42(1), 270
    (1967)), in the dB/km form given by Stojanovic (2007), valid above a few hundred Hz."""
    f2 = f_khz * f_khz
    return 0.11 * f2 / (1.0 + f2) + 44.0 * f2 / (4100.0 + f2) + 2.75e-4 * f2 + 0.003


def transmission_loss(distance: float, f_khz: float, spreading: float) -> float:
    """TL (dB re 1 m) = 10 k log10(d) + alpha(f) d / 1000, k the spreading exponent (1
    cylindrical, 1.5 practical, 2 spherical); distances under 1 m count as 1 m."""
    d = max(distance, 1.0)
    return 10.0 * spreading * math.log10(d) + thorp_absorption(f_khz) * d / 1000.0


def noise_spectrum_db(f_khz: float, shipping: float, wind: float) -> float:
    """Ambient noise power spectral density (dB re 1 uPa^2/Hz) at f kHz: turbulence, shipping
    (activity 0..1), wind (m/s) and thermal noise, summed in power (the Wenz-curve model of
    Coates 1989, as given by Stojanovic 2007)."""
    lf = math.log10(f_khz)
    turbulence = 17.0 - 30.0 * lf
    ships = 40.0 + 20.0 * (shipping - 0.5) + 26.0 * lf - 60.0 * math.log10(f_khz + 0.03)
    waves = 50.0 + 7.5 * math.sqrt(wind) + 20.0 * lf - 40.0 * math.log10(f_khz + 0.4)
    thermal = -15.0 + 20.0 * lf
    return 10.0 * math.log10(sum(10.0 ** (x / 10.0) for x in (turbulence, ships, waves, thermal)))


def band_noise_db(f_khz: float, bandwidth_khz: float, shipping: float, wind: float,
                  points: int = 101) -> float:
    """Noise level NL (dB re 1 uPa^2) in the band f +- B/2: the spectral density integrated
    over the band by the trapezoidal rule on `points` equally spaced frequencies."""
    lo, hi = f_khz - bandwidth_khz / 2.0, f_khz + bandwidth_khz / 2.0
    step = (hi - lo) / (points - 1)
    psd = [10.0 ** (noise_spectrum_db(lo + k * step, shipping, wind) / 10.0)
           for k in range(points)]
    power = step * 1000.0 * (sum(psd) - 0.5 * (psd[0] + psd[-1]))    # uPa^2 (step in Hz)
    return 10.0 * math.log10(power)
