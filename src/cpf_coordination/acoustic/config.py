"""The acoustic channel's configuration: water, geometry limits, modem, TDMA and burst loss, and
the SNR it gives at a distance (the passive sonar equation, docs/acoustic.md, "SNR").
"""
from __future__ import annotations

from dataclasses import dataclass, field

from ..loss import GilbertElliott
from .modem import ModemParams, Tdma, frame_error_rate
from .propagation import band_noise_db, transmission_loss

__all__ = ["AcousticConfig"]


@dataclass(frozen=True)
class AcousticConfig:
    """Everything the acoustic channel needs besides the graph, dt and the seed."""

    sound_speed: float                  # c (m/s)
    max_range: float                    # hard maximum range (m): beyond it nothing arrives
    max_speed: float                    # bound on every vehicle's speed (m/s), for tau_bar
    modem: ModemParams
    spreading: float = 1.5              # k of 10 k log10(d)
    shipping: float = 0.5               # shipping activity 0..1 (ambient noise)
    wind: float = 5.0                   # wind speed (m/s) (ambient noise)
    tdma: Tdma | None = None            # None: random access (send when the modem is free)
    backoff: float = 0.0                # random access: each frame held U[0, backoff] s
    burst: GilbertElliott | None = None
    noise_db: float = field(init=False)  # NL in the modem's band (dB re 1 uPa^2)

    def __post_init__(self):
        m = self.modem
        object.__setattr__(self, "noise_db", band_noise_db(m.carrier_khz, m.bandwidth_khz,
                                                           self.shipping, self.wind))

    def snr_db(self, distance: float) -> float:
        """SNR = SL - TL(d) - NL (omnidirectional transducers: no directivity index)."""
        m = self.modem
        return m.source_level - transmission_loss(distance, m.carrier_khz, self.spreading) \
            - self.noise_db

    def frame_error_rate(self, distance: float, bits: int) -> float:
        m = self.modem
        return frame_error_rate(self.snr_db(distance), 1000.0 * m.bandwidth_khz, m.bit_rate,
                                bits, m.modulation)
