"""The virtual stand: the simulated rig, generated chunk by chunk like the hardware delivers it.

What a run of the virtual stand holds:

- **table**: the kinematic acceleration of a slider-crank table. With crank angle theta(t),
  crank radius r and rod length L, the table moves as x = r cos(theta) + (r^2 / 4L) cos(2 theta)
  (the second harmonic of the crank), so
  a_g = -A [(theta' / w0)^2 (cos theta + lam cos 2 theta)
            + (theta'' / w0^2) (sin theta + lam / 2 sin 2 theta)],
  A = r w0^2 the fundamental amplitude (the campaign's table amplitude), lam = r / L. The crank
  speed wobbles slowly, theta' = w0 (1 + eps cos(w_w t + psi)), as a motor under a varying load.
- **frame** (and pendulum): the linear model in its base-excitation form driven by a_g, by the
  exact discretisation (first-order hold) carried from chunk to chunk; the frame accelerometer
  measures the absolute acceleration z'' + a_g. A free pendulum with ``activation_s > 0`` is
  locked until then and released at rest relative to the frame.
- the sensor: Gaussian noise, occasional single-sample gross errors (spikes of 0.5-1.5 g, a
  Poisson process at ``spikes_per_s`` per channel), and a 24-bit ADC over the channel's range
  (the NI-9230's +-30 g when the campaign gives none) that clips and reports an overload.
- **length** (a cable-length sensor): the cable's length, with Gaussian noise of
  ``length_noise_rms_m`` and no gross errors, over a 24-bit ADC of +-range_v (or +-1 m); the
  run's fixed length here, the produced one with a policy in the loop
  (:mod:`pipeline.acquire.virtual_cable`).

Every random stream has its own generator seeded from (seed, run id), and the deterministic
parts are closed forms of time or exact recursions, so a run is the same sample for sample
whatever the chunk size. ``realtime=True`` paces the chunks by the wall clock.
"""

from __future__ import annotations

import dataclasses
import math
import time
import zlib
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from pipeline.acquire.base import Chunk, chunk_samples, pinned_or_now_iso

if TYPE_CHECKING:
    from pipeline.config import Campaign, Channel, Run

G_M_S2 = 9.80665
ADC_BITS = 24
DEFAULT_RANGE_G = 30.0  # NI-9230
CRANK_ROD_RATIO = 0.08  # r / L of the table's slider-crank
SPEED_WOBBLE = 0.004  # relative crank speed variation
WOBBLE_HZ = 0.3
SPIKE_RANGE_G = (0.5, 1.5)
DEFAULT_LENGTH_RANGE_V = 10.0
DEFAULT_LENGTH_RANGE_M = 1.0


@dataclasses.dataclass(frozen=True)
class CrankTable:
    """Closed-form table acceleration of the slider-crank drive, m/s^2 at times t (s)."""

    amplitude_m_s2: float
    frequency_hz: float
    rod_ratio: float = CRANK_ROD_RATIO
    wobble: float = SPEED_WOBBLE
    wobble_hz: float = WOBBLE_HZ
    phase_rad: float = 0.0
    wobble_phase_rad: float = 0.0

    def __call__(self, t_s: np.ndarray) -> np.ndarray:
        w0 = 2 * math.pi * self.frequency_hz
        ww = 2 * math.pi * self.wobble_hz
        slow = ww * t_s + self.wobble_phase_rad
        theta = (
            self.phase_rad
            + w0 * t_s
            + (self.wobble * w0 / ww) * (np.sin(slow) - math.sin(self.wobble_phase_rad))
        )
        speed = 1 + self.wobble * np.cos(slow)  # theta' / w0
        accel = -self.wobble * (ww / w0) * np.sin(slow)  # theta'' / w0^2
        lam = self.rod_ratio
        return np.asarray(
            -self.amplitude_m_s2
            * (
                speed**2 * (np.cos(theta) + lam * np.cos(2 * theta))
                + accel * (np.sin(theta) + 0.5 * lam * np.sin(2 * theta))
            )
        )


def _range_si(channel: Channel) -> float:
    """The channel's ADC range in SI units: +-range_g, or for a length sensor +-range_v over
    its sensitivity (1 m without one)."""
    if channel.role == "length":
        if channel.sensitivity_v_per_m:
            volts = channel.range_v or DEFAULT_LENGTH_RANGE_V
            return abs(volts / channel.sensitivity_v_per_m)
        return DEFAULT_LENGTH_RANGE_M
    return (channel.range_g or DEFAULT_RANGE_G) * G_M_S2


class Structure(Protocol):
    """What the virtual stand's frame is: its response to the table, chunk by chunk, and the
    cable's length over those samples."""

    def cable_length_m(self, n: int) -> np.ndarray: ...
    def response(self, table: np.ndarray, first: int) -> tuple[np.ndarray, np.ndarray]: ...


class _Structure:
    """Frame (and pendulum) response, chunk by chunk, through the model's exact stepper."""

    def __init__(self, campaign: Campaign, run: Run, rate_hz: float) -> None:
        from pipeline.model.parameters import StandParameters
        from pipeline.model.solve_lti import state_space
        from pipeline.model.stepper import SampledStepper

        self._state_space, self._stepper_cls = state_space, SampledStepper
        self.params = StandParameters.from_stand(campaign.stand)
        self.length_m = run.length_m if run.length_m is not None else 1.0
        self.dt_s = 1.0 / rate_hz
        free = run.pendulum == "free" and self.params.pendulum_mass_kg > 0
        self.final_mode = run.pendulum if not free else "free"
        locked_first = free and run.activation_s > 0
        self.mode = "locked" if locked_first else self.final_mode
        self.switch_sample = math.ceil(run.activation_s * rate_hz) if locked_first else None
        self.stepper = self._make(self.mode, None)

    def _make(self, mode: str, state: np.ndarray | None) -> Any:
        a, b = self._state_space(self.params, self.length_m, kind="base", pendulum=mode)
        self.a, self.b = a, b
        return self._stepper_cls(a, b, self.dt_s, state)

    def cable_length_m(self, n: int) -> np.ndarray:
        """What a cable-length sensor reads over the last ``n`` samples: the run's length
        (0 for a run without one, an absent pendulum)."""
        return np.full(n, self.length_m if self.final_mode != "absent" else 0.0)

    def response(self, table: np.ndarray, first: int) -> tuple[np.ndarray, np.ndarray]:
        """Absolute frame and pendulum-bob accelerations (m/s^2) for table samples from
        ``first``; the pendulum one is the frame's while the pendulum is locked or absent."""
        cut = self.switch_sample
        if cut is not None and first < cut < first + table.size:
            k = cut - first
            head = self.response(table[:k], first)
            tail = self.response(table[k:], cut)
            return np.concatenate([head[0], tail[0]]), np.concatenate([head[1], tail[1]])
        if cut is not None and first == cut and self.mode != self.final_mode:
            z, zd = self.stepper.state_at(table[0])
            self.mode = self.final_mode
            self.stepper = self._make(self.mode, np.array([z, 0.0, zd, 0.0]))
        states = self.stepper.step(table)
        rates = self.a @ states + np.outer(self.b, table)
        n = self.a.shape[0] // 2
        frame = rates[n] + table
        if n == 1:
            return frame, frame
        return frame, frame + self.length_m * rates[n + 1]


class VirtualSource:
    """A run of the virtual stand as a :class:`~pipeline.acquire.base.RunSource`."""

    kind = "virtual"

    def __init__(
        self,
        campaign: Campaign,
        run: Run,
        *,
        realtime: bool = False,
        chunk: int | None = None,
        table: CrankTable | None = None,
    ) -> None:
        acq = campaign.acquisition
        assert acq.sample_rate_hz is not None  # a campaign that records declares its rate
        self.channels = acq.channels
        self.settings = acq.virtual
        self.requested_rate_hz = self.actual_rate_hz = float(acq.sample_rate_hz)
        self.total_samples = round(campaign.duration_s(run) * self.actual_rate_hz)
        self.chunk = chunk or chunk_samples(self.actual_rate_hz)
        self.realtime = realtime
        self.warnings: list[str] = []
        seeds = np.random.SeedSequence([self.settings.seed, zlib.crc32(run.id.encode())])
        phases, *streams = seeds.spawn(1 + 2 * len(self.channels))
        self._noise = [np.random.default_rng(s) for s in streams[: len(self.channels)]]
        self._spikes = [np.random.default_rng(s) for s in streams[len(self.channels) :]]
        self.table = table or self._crank(campaign, run, np.random.default_rng(phases))
        self._structure: Structure = _Structure(campaign, run, self.actual_rate_hz)
        self._next_spike = [self._spike_gap(rng) for rng in self._spikes]
        ranges = [_range_si(c) for c in self.channels]
        self._range = np.array(ranges)[:, None]
        self._lsb = 2 * self._range / 2**ADC_BITS
        self._done = 0
        self._t0 = 0.0

    def _crank(self, campaign: Campaign, run: Run, rng: np.random.Generator) -> CrankTable | None:
        phase, wobble_phase = rng.uniform(0, 2 * math.pi, 2)
        if run.excitation_hz is None:
            return None  # ambient or free-decay record: the table stands still
        return CrankTable(
            campaign.table_amplitude_m_s2(run),
            run.excitation_hz,
            phase_rad=float(phase),
            wobble_phase_rad=float(wobble_phase),
        )

    def _spike_gap(self, rng: np.random.Generator) -> float:
        rate = self.settings.spikes_per_s
        return math.inf if rate <= 0 else rng.exponential(self.actual_rate_hz / rate)

    def source_info(self) -> dict[str, Any]:
        v = self.settings
        return {
            "kind": "virtual",
            "seed": v.seed,
            "noise_rms_m_per_s2": v.noise_rms_m_per_s2,
            "spikes_per_s": v.spikes_per_s,
            "adc_bits": ADC_BITS,
            "table": None
            if self.table is None
            else {k: v for k, v in dataclasses.asdict(self.table).items()},
            "model": "linear, base excitation, exact discretisation (first-order hold)",
        }

    def start(self) -> str:
        import scipy.signal  # noqa: F401  (the stepper's; imported here, not in the first read)

        self._t0 = time.monotonic()
        return pinned_or_now_iso()

    def read(self) -> Chunk | None:
        if self._done >= self.total_samples:
            return None
        n = min(self.chunk, self.total_samples - self._done)
        data = self.generate(self._done, n)
        if self.realtime:
            # each chunk is handed over when its last sample would have been measured; a chunk
            # that comes late moves the schedule on rather than letting the next ones burst
            due = self._t0 + (self._done + n) / self.actual_rate_hz
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                self._t0 -= delay
        self._done += n
        clipped = np.abs(data) >= self._range
        overloaded = tuple(int(i) for i in np.flatnonzero(clipped.any(axis=1)))
        np.clip(data, -self._range, self._range - self._lsb, out=data)
        return Chunk(data, overloaded)

    def generate(self, first: int, n: int) -> np.ndarray:
        """Samples ``first`` to ``first + n`` of every channel before clipping, m/s^2."""
        t_s = (first + np.arange(n)) / self.actual_rate_hz
        table = np.zeros(n) if self.table is None else self.table(t_s)
        frame, bob = self._structure.response(table, first)
        length = self._structure.cable_length_m(n)
        signals = {"table": table, "frame": frame, "pendulum": bob, "length": length}
        data = np.empty((len(self.channels), n))
        for i, channel in enumerate(self.channels):
            data[i] = signals.get(channel.role, 0.0)
            if channel.role == "length":  # a draw-wire sensor: its own noise, no gross errors
                data[i] += self.settings.length_noise_rms_m * self._noise[i].standard_normal(n)
                continue
            data[i] += self.settings.noise_rms_m_per_s2 * self._noise[i].standard_normal(n)
            self._add_spikes(i, data[i], first)
        return np.asarray(np.round(data / self._lsb) * self._lsb)

    def _add_spikes(self, i: int, row: np.ndarray, first: int) -> None:
        rng = self._spikes[i]
        while self._next_spike[i] < first + row.size:
            k = int(self._next_spike[i]) - first
            size_g = rng.uniform(*SPIKE_RANGE_G) * (1 if rng.random() < 0.5 else -1)
            row[k] += size_g * G_M_S2
            self._next_spike[i] += max(1.0, self._spike_gap(rng))

    def close(self) -> None:
        return None
