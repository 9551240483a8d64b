"""Time signals: hand trajectories, force profiles and command profiles.

Each signal is a frozen dataclass with ``value(t)`` and ``rate(t)`` (its time
derivative), vectorized over numpy arrays of times (s). The same shapes serve
a hand position (m), a force (N) or a duty cycle, so they are unit-agnostic:
the caller says what the value means.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numba as nb
import numpy as np

from .errors import ParameterError
from .params import Validated, build, check_choice, param, read_text


@dataclass(frozen=True)
class Hold(Validated):
    """A constant ``level``."""

    level: float = param("signal", "the constant value", default=0.0)

    kind = "hold"

    def grid_row(self) -> tuple[float, ...]:
        """This signal as a row of :func:`on_grid`'s compiled evaluator."""
        return (_HOLD, self.level)

    def value(self, t):
        return np.full(np.shape(t), self.level)

    def rate(self, t):
        return np.zeros(np.shape(t))


@dataclass(frozen=True)
class Ramp(Validated):
    """``start`` until ``delay``, then slope ``rate_of_change`` for ``ramp_time``, then hold."""

    start: float = param("signal", "value before the ramp", default=0.0)
    rate_of_change: float = param("signal/s", "slope of the ramp", default=0.0)
    delay: float = param("s", "time the ramp starts", ge=0.0, default=0.0)
    ramp_time: float = param("s", "how long the ramp lasts", ge=0.0, finite=False,
                             default=math.inf)

    kind = "ramp"

    def grid_row(self) -> tuple[float, ...]:
        """This signal as a row of :func:`on_grid`'s compiled evaluator."""
        return (_RAMP, self.start, self.rate_of_change, self.delay, self.ramp_time,
                self.delay + self.ramp_time)

    def value(self, t):
        tau = np.clip(np.asarray(t, dtype=float) - self.delay, 0.0, self.ramp_time)
        return self.start + self.rate_of_change * tau

    def rate(self, t):
        t = np.asarray(t, dtype=float)
        on = (t >= self.delay) & (t < self.delay + self.ramp_time)
        return np.where(on, self.rate_of_change, 0.0)


@dataclass(frozen=True)
class Sine(Validated):
    """``offset + amplitude * sin(2 pi f t + phase)``."""

    amplitude: float = param("signal", "amplitude", default=0.0)
    frequency: float = param("Hz", "frequency f", ge=0.0, default=1.0)
    offset: float = param("signal", "mean value", default=0.0)
    phase: float = param("rad", "phase at t = 0", default=0.0)

    kind = "sine"

    def grid_row(self) -> tuple[float, ...]:
        """This signal as a row of :func:`on_grid`'s compiled evaluator."""
        w = 2.0 * math.pi * self.frequency
        return (_SINE, w, self.offset, self.amplitude, self.phase, self.amplitude * w)

    def value(self, t):
        w = 2.0 * math.pi * self.frequency
        return self.offset + self.amplitude * np.sin(w * np.asarray(t, dtype=float) + self.phase)

    def rate(self, t):
        w = 2.0 * math.pi * self.frequency
        return self.amplitude * w * np.cos(w * np.asarray(t, dtype=float) + self.phase)


@dataclass(frozen=True)
class Chirp(Validated):
    """Linear chirp ``offset + amplitude sin(2 pi (f0 t + (f1 - f0) t^2 / (2 T)))``.

    The frequency sweeps from ``f0`` to ``f1`` over ``sweep_time`` ``T`` and
    keeps sweeping at the same rate after it.
    """

    amplitude: float = param("signal", "amplitude", default=0.0)
    start_frequency: float = param("Hz", "frequency f0 at t = 0", ge=0.0, default=0.1)
    end_frequency: float = param("Hz", "frequency f1 at sweep_time", ge=0.0, default=10.0)
    sweep_time: float = param("s", "time T to sweep from f0 to f1", gt=0.0, default=10.0)
    offset: float = param("signal", "mean value", default=0.0)

    kind = "chirp"

    def grid_row(self) -> tuple[float, ...]:
        """This signal as a row of :func:`on_grid`'s compiled evaluator."""
        k = (self.end_frequency - self.start_frequency) / self.sweep_time
        return (_CHIRP, self.start_frequency, 0.5 * k, 2.0 * math.pi, self.offset,
                self.amplitude, k)

    def _phase(self, t):
        k = (self.end_frequency - self.start_frequency) / self.sweep_time
        return 2.0 * math.pi * (self.start_frequency * t + 0.5 * k * t * t)

    def value(self, t):
        t = np.asarray(t, dtype=float)
        return self.offset + self.amplitude * np.sin(self._phase(t))

    def rate(self, t):
        t = np.asarray(t, dtype=float)
        k = (self.end_frequency - self.start_frequency) / self.sweep_time
        return self.amplitude * np.cos(self._phase(t)) * 2.0 * math.pi * (
            self.start_frequency + k * t)


@dataclass(frozen=True)
class Multisine(Validated):
    """A periodic sum of cosines, ``sum_k a cos(2 pi f_k t + phi_k)``, for identification.

    ``count`` frequencies log-spaced from ``low`` to ``high`` Hz, each rounded to a
    whole number of cycles in ``record`` seconds (so the signal repeats exactly every
    ``record`` seconds and a discrete Fourier transform of one record has no leakage);
    Schroeder's phases ``phi_k = -pi k (k - 1) / n`` keep the crest factor low
    (Schroeder, IEEE Trans. Information Theory 16(1), 1970).
    """

    amplitude: float = param("signal", "amplitude of each component", default=1.0)
    low: float = param("Hz", "lowest frequency", gt=0.0, default=0.5)
    high: float = param("Hz", "highest frequency", gt=0.0, default=10.0)
    count: int = param("1", "number of components", ge=1, integer=True, default=20)
    record: float = param("s", "period of the signal", gt=0.0, default=10.0)
    offset: float = param("signal", "mean value", default=0.0)

    kind = "multisine"

    def frequencies(self) -> np.ndarray:
        f = np.logspace(np.log10(self.low), np.log10(self.high), self.count)
        return np.unique(np.maximum(1, np.round(f * self.record))) / self.record

    def _phases(self, n: int) -> np.ndarray:
        k = np.arange(1, n + 1)
        return -np.pi * k * (k - 1) / n

    def _angles(self, t):
        t = np.asarray(t, dtype=float)
        w = 2 * np.pi * self.frequencies()[:, None]
        return t.shape, w, w * t.reshape(1, -1) + self._phases(w.shape[0])[:, None]

    def value(self, t):
        shape, _, angle = self._angles(t)
        return (self.offset + self.amplitude * np.cos(angle).sum(axis=0)).reshape(shape)

    def rate(self, t):
        shape, w, angle = self._angles(t)
        return (-self.amplitude * (w * np.sin(angle)).sum(axis=0)).reshape(shape)


@dataclass(frozen=True)
class Table:
    """Samples ``(time, value)`` interpolated linearly, held flat past the ends.

    As a hand trajectory its rate is piecewise constant, so the hand's damping
    force jumps at each sample; the engine's first-order hold is exact for it
    only where the table's times fall on sub-step boundaries.
    """

    time: tuple[float, ...]
    values: tuple[float, ...]
    source: str = ""

    kind = "csv"

    def __post_init__(self) -> None:
        t = np.asarray(self.time, dtype=float)
        v = np.asarray(self.values, dtype=float)
        where = self.source or "table"
        if t.ndim != 1 or t.size < 2 or t.shape != v.shape:
            raise ParameterError(f"{where}: needs at least two (time, value) rows")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise ParameterError(f"{where}: every time and value must be a finite number")
        if np.any(np.diff(t) <= 0.0):
            raise ParameterError(f"{where}: times must increase strictly")
        # tuples of floats whatever was given (arrays, lists): a table is frozen, so that
        # the same object is the same signal from one run to the next
        object.__setattr__(self, "time", tuple(float(x) for x in t))
        object.__setattr__(self, "values", tuple(float(x) for x in v))

    @classmethod
    def from_csv(cls, path: str | Path) -> Table:
        """Read a two-column CSV (time in s, value); a header line is skipped."""
        path = Path(path)
        text = read_text(path, "CSV file")
        rows = []
        for n, line in enumerate(text.splitlines()):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            cells = [c.strip() for c in line.split(",")]
            try:
                rows.append((float(cells[0]), float(cells[1])))
            except (ValueError, IndexError):
                if n == 0 and not rows:
                    continue  # header
                raise ParameterError(
                    f"{path}: line {n + 1} is not 'time, value' numbers: {line!r}"
                ) from None
        if not rows:
            raise ParameterError(f"{path}: no (time, value) rows")
        t, v = zip(*rows, strict=True)
        return cls(tuple(t), tuple(v), source=str(path))

    def value(self, t):
        return np.interp(np.asarray(t, dtype=float), self.time, self.values)

    def rate(self, t):
        tt = np.asarray(self.time)
        slopes = np.diff(self.values) / np.diff(tt)
        idx = np.searchsorted(tt, np.asarray(t, dtype=float), side="right") - 1
        inside = (idx >= 0) & (idx < slopes.size)
        return np.where(inside, slopes[np.clip(idx, 0, slopes.size - 1)], 0.0)


# codes of grid_row()'s first entry
_HOLD, _RAMP, _SINE, _CHIRP = 0.0, 1.0, 2.0, 3.0

#: grid points between two exact evaluations of a sine's / a chirp's sin and cos
SINE_ANCHOR = 64
CHIRP_ANCHOR = 32
#: what on_grid promises against numpy's value/rate for a sine or chirp: within this
#: fraction of the signal's scale (see on_grid)
GRID_RELATIVE_ERROR = 1e-12


@nb.njit(cache=True)
def _grid(row, value_gain, rate_gain, with_rate, step, first, out, rate_out):
    """``out[j - first] = value_gain x(t_j) [+ rate_gain x'(t_j)]``, ``t_j = j step``,
    ``j = first, ..., first + out.size - 1``, for a :meth:`grid_row` (see :func:`on_grid`);
    where ``rate_out`` is not empty (and ``with_rate`` false), ``out`` gets ``x(t_j)`` and
    ``rate_out`` ``x'(t_j)`` from the same pass (:func:`on_grid_pair`).

    Hold and ramp: every value with the operations, in the order, of the signal's numpy
    ``value``/``rate``, so the same number to the last bit. Sine and chirp: exactly so
    at every anchor ``j`` (a multiple of :data:`SINE_ANCHOR` / :data:`CHIRP_ANCHOR`),
    and from one anchor to the next the angle's sine and cosine are advanced by
    rotation (``sin(a + d) = s cos d + c sin d``, ``cos(a + d) = c cos d - s sin d``),
    which costs four products instead of a ``sin`` and a ``cos``; a chirp's step ``d``
    grows by the constant ``2 pi k h^2``, itself advanced by rotation. Each rotation
    adds a few ulps; re-anchoring bounds the drift (tests/test_signals.py checks it
    against numpy at every point). The anchors are global multiples, so a block that
    starts at ``first`` holds the same numbers as the whole grid from 0 (the live
    simulated device evaluates the hand by blocks)."""
    kind = row[0]
    count = out.size
    end = first + count
    pair = rate_out.size > 0
    if kind == _HOLD or kind == _RAMP:
        for j in range(first, end):
            t = float(j) * step
            if kind == _HOLD:
                x = row[1]
                r = 0.0
            else:
                tau = t - row[3]
                tau = 0.0 if tau < 0.0 else (row[4] if tau > row[4] else tau)
                x = row[1] + row[2] * tau
                r = row[2] if (t >= row[3] and t < row[5]) else 0.0
            out[j - first] = value_gain * x + rate_gain * r if with_rate else x
            if pair:
                rate_out[j - first] = r
    elif kind == _SINE:
        w = row[1]
        offset = row[2]
        amplitude = row[3]
        phase = row[4]
        amp_w = row[5]
        d = w * step
        sin_d = math.sin(d)
        cos_d = math.cos(d)
        sin_4d = math.sin(4.0 * d)
        cos_4d = math.cos(4.0 * d)
        for a in range(first - first % SINE_ANCHOR, end, SINE_ANCHOR):
            # four interleaved rotations by 4 d (points a + 4 g + lane), so that four
            # independent chains of products run side by side: one chain is bound by
            # its multiply-add latency (1.7 ms for 600,001 points, four: 0.6 ms)
            angle = w * (float(a) * step) + phase
            s0 = math.sin(angle)
            c0 = math.cos(angle)
            s1 = s0 * cos_d + c0 * sin_d
            c1 = c0 * cos_d - s0 * sin_d
            s2 = s1 * cos_d + c1 * sin_d
            c2 = c1 * cos_d - s1 * sin_d
            s3 = s2 * cos_d + c2 * sin_d
            c3 = c2 * cos_d - s2 * sin_d
            stop = min(a + SINE_ANCHOR, end)
            for g in range(a, stop, 4):
                if first <= g + 0 < stop:
                    x = offset + amplitude * s0
                    out[g + 0 - first] = (value_gain * x + rate_gain * (amp_w * c0)
                                        if with_rate else x)
                    if pair:
                        rate_out[g + 0 - first] = amp_w * c0
                if first <= g + 1 < stop:
                    x = offset + amplitude * s1
                    out[g + 1 - first] = (value_gain * x + rate_gain * (amp_w * c1)
                                        if with_rate else x)
                    if pair:
                        rate_out[g + 1 - first] = amp_w * c1
                if first <= g + 2 < stop:
                    x = offset + amplitude * s2
                    out[g + 2 - first] = (value_gain * x + rate_gain * (amp_w * c2)
                                        if with_rate else x)
                    if pair:
                        rate_out[g + 2 - first] = amp_w * c2
                if first <= g + 3 < stop:
                    x = offset + amplitude * s3
                    out[g + 3 - first] = (value_gain * x + rate_gain * (amp_w * c3)
                                        if with_rate else x)
                    if pair:
                        rate_out[g + 3 - first] = amp_w * c3
                s0, c0 = s0 * cos_4d + c0 * sin_4d, c0 * cos_4d - s0 * sin_4d
                s1, c1 = s1 * cos_4d + c1 * sin_4d, c1 * cos_4d - s1 * sin_4d
                s2, c2 = s2 * cos_4d + c2 * sin_4d, c2 * cos_4d - s2 * sin_4d
                s3, c3 = s3 * cos_4d + c3 * sin_4d, c3 * cos_4d - s3 * sin_4d
    else:  # _CHIRP: phase = 2 pi (f0 t + k t^2 / 2), row = (code, f0, k/2, 2 pi, offset, a, k)
        f0 = row[1]
        half_k = row[2]
        two_pi = row[3]
        offset = row[4]
        amplitude = row[5]
        k = row[6]
        e = two_pi * k * step * step  # the growth of the phase's step per grid point
        sin_e = math.sin(e)
        cos_e = math.cos(e)
        for a in range(first - first % CHIRP_ANCHOR, end, CHIRP_ANCHOR):
            t = float(a) * step
            ph = two_pi * (f0 * t + half_k * t * t)
            sa = math.sin(ph)
            ca = math.cos(ph)
            d = two_pi * step * (f0 + k * step * (float(a) + 0.5))  # phase(t_a+1) - phase(t_a)
            sd = math.sin(d)
            cd = math.cos(d)
            for j in range(a, min(a + CHIRP_ANCHOR, end)):
                if j >= first:
                    x = offset + amplitude * sa
                    if with_rate or pair:
                        t = float(j) * step
                        r = amplitude * ca * 2.0 * math.pi * (f0 + k * t)
                        if pair:
                            out[j - first] = x
                            rate_out[j - first] = r
                        else:
                            out[j - first] = value_gain * x + rate_gain * r
                    else:
                        out[j - first] = x
                sn = sa * cd + ca * sd
                ca = ca * cd - sa * sd
                sa = sn
                sn = sd * cos_e + cd * sin_e
                cd = cd * cos_e - sd * sin_e
                sd = sn


def on_grid(signal, count: int, step: float, value_gain: float = 1.0,
            rate_gain: float | None = None, first: int = 0) -> np.ndarray:
    """``value_gain x(t) + rate_gain x'(t)`` (or ``x(t)`` alone when ``rate_gain`` is
    None) at ``t = (first + arange(count)) * step`` (s).

    Why: the engine needs the hand's reference force at every sub-step boundary,
    600,001 times for a minute at 10 kHz; numpy's ``value`` and ``rate`` make a
    dozen passes over such arrays, half of a whole run (bench/bench_engine.py). A
    signal with a :meth:`grid_row` (hold, ramp, sine, chirp) is evaluated in one
    compiled pass instead (:func:`_grid`); the others (multisine, a table) by numpy.

    Numbers: a hold and a ramp are numpy's ``value``/``rate``, bit for bit. A sine
    and a chirp are numpy's at every anchor and within round-off of it between them:
    ``|on_grid - numpy| <= GRID_RELATIVE_ERROR * scale`` with ``scale = |value_gain|
    (|offset| + |amplitude|) + |rate_gain| max |rate|``, and in practice a few
    ``1e-15`` of it: each rotation adds about two ulps, and numpy's own angle
    ``w t + phase`` is rounded to ``eps |w t|`` (which bounds how close any two
    evaluations can agree). Departure: before, every point was numpy's to the bit; a
    ``sin`` and a ``cos`` per point cost 6.5 ms of a 60 s run, the rotation 0.5 ms.
    The numbers depend on the grid point ``first + j`` only, not on ``first``, so a
    block evaluated on its own equals the same slice of the whole grid.
    """
    if first < 0:
        raise ParameterError(f"on_grid: first = {first!r} is not allowed: must be >= 0")
    row = getattr(signal, "grid_row", None)
    if row is None:
        t = (first + np.arange(count)) * step
        if rate_gain is None:
            return np.asarray(signal.value(t), dtype=float)
        return value_gain * signal.value(t) + rate_gain * signal.rate(t)
    out = np.empty(count)
    with_rate = rate_gain is not None
    _grid(np.array(row(), dtype=float), float(value_gain),
          float(rate_gain) if with_rate else 0.0, with_rate, float(step), int(first), out,
          _NO_RATE)
    return out


#: ``_grid``'s ``rate_out`` when only ``out`` is asked for
_NO_RATE = np.zeros(0)


def on_grid_pair(signal, value_out: np.ndarray, rate_out: np.ndarray, step: float,
                 first: int = 0) -> None:
    """``x(t)`` into ``value_out`` and ``x'(t)`` into ``rate_out`` (two float64 vectors of
    one length ``count``) at ``t = (first + arange(count)) * step`` (s), from one pass:
    the numbers of ``on_grid(signal, count, step, first=first)`` and of ``on_grid(signal,
    count, step, 0.0, 1.0, first)``, to the bit (but the sign of a zero rate, which
    ``0.0 x + 1.0 x'`` makes +0: the one pass writes ``x'`` itself). Why: an n-joint run's
    hand needs its anchor and its rate on the sub-step grid (600,001 points for a minute),
    and a sine's or a chirp's rotation was made twice for them."""
    row = getattr(signal, "grid_row", None)
    if row is None:
        count = value_out.size
        value_out[:] = on_grid(signal, count, step, first=first)
        rate_out[:] = on_grid(signal, count, step, 0.0, 1.0, first)
        return
    if first < 0:
        raise ParameterError(f"on_grid: first = {first!r} is not allowed: must be >= 0")
    _grid(np.array(row(), dtype=float), 1.0, 0.0, False, float(step), int(first), value_out,
          rate_out)


SIGNALS = {cls.kind: cls for cls in (Hold, Ramp, Sine, Chirp, Multisine)}
SIGNAL_KINDS = (*SIGNALS, "csv")


def signal_from_dict(spec: dict, where: str, base_dir: Path | None = None):
    """Build a signal from a scenario table such as ``{type = "sine", amplitude = 0.03}``."""
    if not isinstance(spec, dict):
        raise ParameterError(f"{where} = {spec!r} is not allowed: must be a table with a type, "
                             "e.g. {{ type = \"sine\", amplitude = 0.01 }}")
    spec = dict(spec)
    kind = check_choice(f"{where}.type", spec.pop("type", None), SIGNAL_KINDS)
    if kind == "csv":
        path = spec.pop("path", None)
        if not isinstance(path, str):
            raise ParameterError(f"{where}.path = {path!r} is not allowed: must be a file path")
        if spec:
            raise ParameterError(f"{where}: unknown field(s) {', '.join(sorted(spec))}; "
                                 "allowed: type, path")
        p = Path(path)
        if base_dir is not None and not p.is_absolute():
            p = base_dir / p
        return Table.from_csv(p)
    return build(SIGNALS[kind], spec, where)


#: One vocabulary for every file of runs (issue 18): a column name means the same thing
#: in :func:`hapticlab.simulate`'s results (the reference), a live run's snapshots and
#: recordings (:mod:`hapticlab.runtime.layout`) and a sweep's signals. Name -> meaning.
#: A live run fills the true-state columns for the ``sim`` device only (NaN otherwise);
#: ``controller.NAME`` and ``environment.N.FIELD`` columns are named by their owners.
COLUMNS = {
    "time_s": "t_k = k T, the tick's nominal time (s)",
    "position_m": "the TCP's true position (m)",
    "velocity_m_per_s": "the TCP's true velocity (m/s)",
    "current_A": "the motor's true current (A)",
    "hand_position_m": "where the hand wants the TCP (m)",
    "hand_force_N": "the hand's force on the TCP, +x (N)",
    "environment_force_N": "the virtual environment's force at the true state (N)",
    "friction_force_N": "the friction force on the TCP (N)",
    "duty_commanded": "the duty sent for [t_k, t_(k+1)), after the start ramp (and, live, "
                      "the safety stage) (1)",
    "duty_applied": "the duty the bridge applies over [t_k, t_(k+1)), clipped to +-1 (1)",
    "voltage_V": "the voltage applied to the motor (V)",
    "saturated": "1 where the amplifier's voltage saturated",
    "current_limited": "1 where the current limit lowered the voltage",
    "at_end_stop": "1 where the TCP touched an end stop",
    "actuator_work_J": "the motor's work on the TCP since t = 0, when [simulation] port_work = "
                       "true (J)",
    "measured_position_m": "the conditioned encoder reading the law saw (m)",
    "measured_velocity_m_per_s": "the filtered velocity estimate the law saw (m/s)",
    "measured_current_A": "the filtered current reading the law saw (A)",
    "measured_force_N": "the conditioned force-sensor reading, hand on TCP, +x (N)",
    "controller.duty_command": "the control law's command out[0], before the safety stage (1)",
    # live only
    "tick": "k, the tick's number from 0",
    "wall_time_s": "when the tick really started, from the run's start (s)",
    "tick_duration_s": "how long the tick's work took (s)",
    "measured_environment_force_N": "the environment's force at the measured state (N)",
    "duty_applied_before": "the duty the device reports it held over [t_(k-1), t_k) (1)",
    "duty_mismatch": "1 where duty_applied_before is not the duty commanded the tick before",
    "force_scale": "the safety stage's envelope, 0 to 1 (the start ramp)",
    "fresh": "1 where the readings were new this tick",
    "fault": "the latched fault's code, 0 none",
    "overruns": "overruns so far",
    "stamp": "k again (the row's seqlock stamp)",
}
