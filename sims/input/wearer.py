"""The wearer: a tremor torque at the wrist and a voluntary wrist trajectory, both as functions of time.

Everything is evaluated once for the whole run over the tick times (vectorised, fast); the closed loop
indexes the (T, B) tables. docs/tremor.md ("Tremor and voluntary models") gives the equations and the
sources of every default (docs/parameters.md, "Essential tremor").

Tremor kinds (`TremorConfig.kind`):

* ``"model"`` — τ(t) = A(t)·[sin φ + a2·sin(2φ + ψ)], dφ/dt = 2π f(t), f = f0 + d(t) with d an
  Ornstein–Uhlenbeck (OU) drift (σ_d, correlation τ_d) clipped to ±drift_limit, and
  A(t) = A0·max(0, 1 + m(t)) with m an OU modulation (σ_m, τ_m). Both OU processes start in their
  stationary distribution and are discretised exactly (x ← x·e^{−Δt/τ} + σ·√(1 − e^{−2Δt/τ})·n);
  the initial phase is uniform on [0, 2π). `frequency_hz` is the true instantaneous fundamental f(t),
  `amplitude_nm` is A(t) (the fundamental's amplitude; the peak torque is larger by the harmonic).
* ``"noise"`` — Gaussian white noise through a 4th-order Butterworth band-pass `band_hz` (zero-phase is not
  needed: it is causal, started 2 s before the first tick so it is stationary), scaled by the filter's
  exact noise gain so that the expected RMS is `amplitude_nm`. `frequency_hz` is NaN, `amplitude_nm` is
  √2·RMS (the amplitude of a sinusoid of the same power).
* ``"replay"`` — a recorded trace from CSV (`path`, `column`, `time_column`), linearly interpolated onto the
  ticks; the same trace for every batch member. `column = "torque_nm"` is used as is;
  `column = "angle_rad"` is converted to the equivalent wrist torque through the wrist's linear
  impedance τ = I·θ̈ + c·θ̇ + k·(θ − mean θ), with I, c, k the `wrist_*` fields (defaults: the forearm
  model's joint-space inertia with cuffs and cylinder, passive + `wrist_muscle` damping and stiffness,
  models/README.md); θ̇ and θ̈ are central differences on the file's own samples after a zero-phase
  Butterworth low-pass (4th order, `replay_lowpass_hz`, applied forwards and backwards) that keeps
  differentiation from amplifying the sensor noise. `frequency_hz` and `amplitude_nm` are NaN.

Seeds: member b of a batch draws from `numpy.random.default_rng(SeedSequence(seed, spawn_key=(b,)))`, so
every member is an independent stream and member b is the same whatever the batch size. Alternatively the
caller hands every member its stream (`tremor_torque(..., streams=...)`): `member_rng(seeds[i], 0)` makes
member i the single run with seed seeds[i], so members of different seeds are generated in one call.

Voluntary kinds (`VoluntaryConfig.kind`, an angle target in rad, flexion positive, about the neutral
posture; the loop adds the gravity offset of the muscle target, models/README.md): ``"hold"``, ``"sine"``
(held at `offset_rad` before `start_s`, then offset + amplitude·sin(2π f (t − start_s))), ``"min_jerk"``
(Flash & Hogan 1985: θ = θ0 + (θ1 − θ0)·(10s³ − 15s⁴ + 6s⁵), s = (t − start_s)/duration_s, zero velocity
and acceleration at both ends; with `dwell_s` set it waits `dwell_s` at the end and moves back the same
way; with `repeat` it starts over after a further `dwell_s` at the start), ``"replay"`` (CSV, velocity from
central differences on the file's samples).

CSV files: comma-separated, one header line of column names, '#' comment lines anywhere (before the header
too), time strictly increasing. A relative `path` is looked up in `base_dir` (the scenario file's folder)
or the working directory, then in the package's `sims/data/` (so ``path = "tremor-replay.csv"`` finds
the shipped, synthetic example). A run longer than the file is an error, not an extrapolation.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.signal

DATA_DIR = Path(__file__).resolve().parents[1] / "data"
TREMOR_KINDS = ("model", "noise", "replay")
TREMOR_COLUMNS = ("torque_nm", "angle_rad")
VOLUNTARY_KINDS = ("hold", "sine", "min_jerk", "replay")
TREMOR_BAND_HZ = (3.0, 12.0)  # the design band (docs/parameters.md)
VOLUNTARY_MAX_HZ = 2.0  # voluntary motion below 2 Hz (docs/parameters.md)
_NOISE_WARMUP_S = 2.0


def _number(prefix: str, name: str, value, *, lo=None, hi=None, lo_open=False, hi_open=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(value):
        raise ValueError(f"{prefix} option '{name}' = {value!r}: expected a finite number")
    value = float(value)
    bad = (lo is not None and (value <= lo if lo_open else value < lo)) or \
          (hi is not None and (value >= hi if hi_open else value > hi))
    if bad:
        lo_s = "" if lo is None else f"{lo:g} {'<' if lo_open else '<='} "
        hi_s = "" if hi is None else f" {'<' if hi_open else '<='} {hi:g}"
        raise ValueError(f"{prefix} option '{name}' = {value!r}: expected {lo_s}{name}{hi_s}")
    return value


@dataclass(frozen=True)
class TremorConfig:
    """The tremor torque at the wrist (N·m). Defaults: a moderate essential tremor (docs/parameters.md)."""

    kind: str = "model"  # model | noise | replay
    # model
    frequency_hz: float = 6.0  # f0, 3–12 Hz
    amplitude_nm: float = 0.1  # A0 (model) or RMS (noise), N·m; 0.03 mild … 0.3 severe
    harmonic_ratio: float = 0.2  # a2, 0–1 (published 0.1–0.3)
    harmonic_phase_rad: float = 0.0  # ψ
    drift_sigma_hz: float = 0.5  # σ of the OU frequency drift
    drift_correlation_s: float = 2.0  # its correlation time
    drift_limit_hz: float = 1.5  # |f − f0| clipped to this
    modulation_sigma: float = 0.25  # σ of the OU amplitude modulation (relative)
    modulation_correlation_s: float = 1.0
    # noise
    band_hz: tuple[float, float] = TREMOR_BAND_HZ
    # replay
    path: str | None = None
    column: str = "torque_nm"  # torque_nm | angle_rad
    time_column: str = "time_s"
    wrist_inertia_kg_m2: float = 2.999e-3  # angle replay: wrist impedance (models/README.md)
    wrist_damping_nm_s_rad: float = 0.06  # passive 0.03 + wrist_muscle kv 0.03
    wrist_stiffness_nm_rad: float = 3.0  # passive 1.0 + wrist_muscle kp 2.0
    replay_lowpass_hz: float = 20.0  # angle replay: zero-phase low-pass before differentiating

    def __post_init__(self) -> None:
        p = "tremor"
        if self.kind not in TREMOR_KINDS:
            raise ValueError(f"tremor option 'kind' = {self.kind!r}: expected one of {', '.join(TREMOR_KINDS)}")
        set_ = lambda n, v: object.__setattr__(self, n, v)  # noqa: E731
        set_("frequency_hz", _number(p, "frequency_hz", self.frequency_hz, lo=3.0, hi=12.0))
        set_("amplitude_nm", _number(p, "amplitude_nm", self.amplitude_nm, lo=0.0))
        set_("harmonic_ratio", _number(p, "harmonic_ratio", self.harmonic_ratio, lo=0.0, hi=1.0))
        set_("harmonic_phase_rad", _number(p, "harmonic_phase_rad", self.harmonic_phase_rad))
        for name in ("drift_sigma_hz", "drift_limit_hz", "modulation_sigma"):
            set_(name, _number(p, name, getattr(self, name), lo=0.0))
        for name in ("drift_correlation_s", "modulation_correlation_s", "wrist_inertia_kg_m2",
                     "replay_lowpass_hz"):
            set_(name, _number(p, name, getattr(self, name), lo=0.0, lo_open=True))
        for name in ("wrist_damping_nm_s_rad", "wrist_stiffness_nm_rad"):
            set_(name, _number(p, name, getattr(self, name), lo=0.0))
        if self.frequency_hz - self.drift_limit_hz <= 0:
            raise ValueError(f"tremor option 'drift_limit_hz' = {self.drift_limit_hz!r}: expected "
                             f"drift_limit_hz < frequency_hz ({self.frequency_hz!r})")
        try:
            lo, hi = self.band_hz
            lo = _number(p, "band_hz", lo, lo=0.0, lo_open=True)
            hi = _number(p, "band_hz", hi, lo=lo, lo_open=True)
        except (TypeError, ValueError):
            raise ValueError(f"tremor option 'band_hz' = {self.band_hz!r}: expected (lo, hi) in Hz with "
                             "0 < lo < hi") from None
        set_("band_hz", (lo, hi))
        if self.kind == "replay":
            if not isinstance(self.path, (str, Path)) or not str(self.path):
                raise ValueError(f"tremor option 'path' = {self.path!r}: expected the path of a CSV file")
            if self.column not in TREMOR_COLUMNS:
                raise ValueError(f"tremor option 'column' = {self.column!r}: expected one of "
                                 f"{', '.join(TREMOR_COLUMNS)}")
        if not isinstance(self.time_column, str) or not self.time_column:
            raise ValueError(f"tremor option 'time_column' = {self.time_column!r}: expected a column name")


@dataclass(frozen=True)
class VoluntaryConfig:
    """The voluntary wrist angle target (rad, flexion positive, about neutral)."""

    kind: str = "hold"  # hold | sine | min_jerk | replay
    angle_rad: float = 0.0  # hold
    offset_rad: float = 0.0  # sine
    amplitude_rad: float = 0.349  # sine (20°)
    frequency_hz: float = 0.5  # sine, 0 < f <= 2 Hz
    start_rad: float = 0.0  # min_jerk
    end_rad: float = 0.349
    start_s: float = 0.0  # sine and min_jerk: the motion starts here (held before)
    duration_s: float = 1.0  # min_jerk: one movement
    dwell_s: float | None = None  # min_jerk: if set, wait this long at end_rad and move back
    repeat: bool = False  # min_jerk with dwell_s: go back and forth for ever (dwell at both ends)
    path: str | None = None  # replay
    column: str = "angle_rad"
    time_column: str = "time_s"

    def __post_init__(self) -> None:
        p = "voluntary"
        if self.kind not in VOLUNTARY_KINDS:
            raise ValueError(f"voluntary option 'kind' = {self.kind!r}: expected one of "
                             f"{', '.join(VOLUNTARY_KINDS)}")
        set_ = lambda n, v: object.__setattr__(self, n, v)  # noqa: E731
        for name in ("angle_rad", "offset_rad", "amplitude_rad", "start_rad", "end_rad", "start_s"):
            set_(name, _number(p, name, getattr(self, name)))
        set_("frequency_hz", _number(p, "frequency_hz", self.frequency_hz, lo=0.0, hi=VOLUNTARY_MAX_HZ,
                                     lo_open=True))
        set_("duration_s", _number(p, "duration_s", self.duration_s, lo=0.0, lo_open=True))
        if self.dwell_s is not None:
            set_("dwell_s", _number(p, "dwell_s", self.dwell_s, lo=0.0))
        if not isinstance(self.repeat, bool):
            raise ValueError(f"voluntary option 'repeat' = {self.repeat!r}: expected true or false")
        if self.repeat and self.dwell_s is None:
            raise ValueError("voluntary option 'repeat' = True: expected 'dwell_s' to be set as well")
        if self.kind == "replay" and (not isinstance(self.path, (str, Path)) or not str(self.path)):
            raise ValueError(f"voluntary option 'path' = {self.path!r}: expected the path of a CSV file")


@dataclass
class TremorSignal:
    """The tremor for the whole run: (T, B) tables over the tick times."""

    torque_nm: np.ndarray  # (T, B) torque at the wrist, flexion positive
    frequency_hz: np.ndarray  # (T, B) true instantaneous fundamental; NaN if unknown (noise, replay)
    amplitude_nm: np.ndarray  # (T, B) A(t) of the fundamental; √2·RMS for noise; NaN for replay


# ----------------------------------------------------------------------------------------------------
# CSV


def resolve_path(path, base_dir=None) -> Path:
    """The file a scenario's `path` names: absolute, else `base_dir`/path (or ./path), else sims/data/path."""
    p = Path(path)
    tried = [p] if p.is_absolute() else [Path(base_dir or ".") / p, DATA_DIR / p]
    for candidate in tried:
        if candidate.is_file():
            return candidate
    raise ValueError(f"CSV file '{path}' not found (tried {', '.join(str(c) for c in tried)})")


def read_csv_columns(path, columns, *, base_dir=None) -> dict[str, np.ndarray]:
    """Read `columns` (the first is the time column) of a CSV file, validated: every name present, every
    value a finite number, time strictly increasing, at least 2 rows. Errors are ValueErrors naming the
    file, the column and the line."""
    file = resolve_path(path, base_dir)
    with open(file, newline="") as fh:
        lines = [(i + 1, line) for i, line in enumerate(fh) if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise ValueError(f"{file}: no header line")
    header_line, header_text = lines[0]
    header = [h.strip() for h in next(csv.reader([header_text]))]
    idx = {}
    for name in columns:
        if name not in header:
            raise ValueError(f"{file}: column '{name}' missing (line {header_line} has "
                             f"{', '.join(header)})")
        idx[name] = header.index(name)
    data = {name: np.empty(len(lines) - 1) for name in columns}
    for row, (lineno, text) in enumerate(lines[1:]):
        values = next(csv.reader([text]))
        for name, j in idx.items():
            try:
                v = float(values[j])
            except (IndexError, ValueError):
                v = None
            if v is None or not math.isfinite(v):
                given = values[j].strip() if j < len(values) else "(missing)"
                raise ValueError(f"{file}: line {lineno}, column '{name}' = {given!r}: expected a finite number")
            data[name][row] = v
    t = data[columns[0]]
    if len(t) < 2:
        raise ValueError(f"{file}: expected at least 2 data rows, found {len(t)}")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if len(bad):
        lineno = lines[bad[0] + 2][0]
        raise ValueError(f"{file}: line {lineno}, column '{columns[0]}' = {float(t[bad[0] + 1])!r}: time must be "
                         f"strictly increasing (previous row {float(t[bad[0]])!r})")
    return data


def _interp_checked(file_t, values, times_s, path) -> np.ndarray:
    times_s = np.asarray(times_s, dtype=float)
    eps = 1e-9 * max(1.0, abs(file_t[-1]))
    if times_s.size and (times_s[0] < file_t[0] - eps or times_s[-1] > file_t[-1] + eps):
        raise ValueError(f"CSV file '{path}': covers {file_t[0]:g} … {file_t[-1]:g} s, the run needs "
                         f"{times_s[0]:g} … {times_s[-1]:g} s (the run is longer than the file)")
    return np.interp(times_s, file_t, values)


def _check_times(times_s) -> np.ndarray:
    t = np.asarray(times_s, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"times_s: expected a non-empty 1-D array, got shape {t.shape}")
    if not np.all(np.isfinite(t)) or (t.size > 1 and np.any(np.diff(t) <= 0)):
        raise ValueError("times_s: expected finite, strictly increasing tick times")
    return t


# ----------------------------------------------------------------------------------------------------
# Tremor


def member_rng(seed: int, member: int) -> np.random.Generator:
    """The independent random stream of batch member `member` for `seed`."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(member),)))


def ou_process(times_s: np.ndarray, sigma: float, correlation_s: float, normals: np.ndarray) -> np.ndarray:
    """Exactly discretised stationary OU process at `times_s` driven by standard normals (T, ...)."""
    x = np.empty_like(normals)
    if sigma == 0:
        x[...] = 0.0
        return x
    dt = np.diff(times_s)
    uniform = dt.size and np.max(np.abs(dt - dt[0])) <= 1e-9 * abs(dt[0])
    a = np.exp(-(dt[:1] if uniform else dt) / correlation_s)
    gain = sigma * np.sqrt(1.0 - a * a)
    x[0] = sigma * normals[0]
    if uniform:
        # uniform ticks: one IIR filter call, x_k = a·x_{k−1} + g·n_k
        x[1:] = scipy.signal.lfilter([gain[0]], [1.0, -a[0]], normals[1:], axis=0, zi=(a[0] * x[0])[None, ...])[0]
        return x
    for k in range(1, len(times_s)):  # non-uniform ticks
        x[k] = a[k - 1] * x[k - 1] + gain[k - 1] * normals[k]
    return x


def _member_streams(batch_size: int, seed, streams) -> list[np.random.Generator]:
    """Each member's random stream: `streams` as given (one per member), else `member_rng(seed, b)`."""
    if (seed is None) == (streams is None):
        raise ValueError("tremor: expected exactly one of a seed and the members' streams")
    if streams is None:
        return [member_rng(seed, b) for b in range(batch_size)]
    streams = list(streams)
    if len(streams) != batch_size:
        raise ValueError(f"tremor streams: expected one per member (batch_size = {batch_size}), "
                         f"got {len(streams)}")
    if not all(isinstance(s, np.random.Generator) for s in streams):
        raise ValueError("tremor streams: expected numpy.random.Generator objects")
    return streams


def _model(config: TremorConfig, t: np.ndarray, streams: list[np.random.Generator]) -> TremorSignal:
    c = config
    n_t = len(t)
    batch_size = len(streams)
    phase0 = np.empty(batch_size)
    normals = np.empty((2, batch_size, n_t))  # member-major while drawing and filtering (speed)
    for b, rng in enumerate(streams):  # one stream per member; the rest is vectorised over the batch
        phase0[b] = rng.uniform(0.0, 2 * np.pi)
        normals[:, b, :] = rng.standard_normal((2, n_t))
    drift = ou_process(t, c.drift_sigma_hz, c.drift_correlation_s, normals[0].T).T
    f = c.frequency_hz + np.clip(drift, -c.drift_limit_hz, c.drift_limit_hz)
    m = ou_process(t, c.modulation_sigma, c.modulation_correlation_s, normals[1].T).T
    a = c.amplitude_nm * np.maximum(0.0, 1.0 + m)
    phi = np.empty((batch_size, n_t))
    phi[:, 0] = phase0
    phi[:, 1:] = phase0[:, None] + np.cumsum(np.pi * (f[:, 1:] + f[:, :-1]) * np.diff(t), axis=1)  # ∫ 2π f dt
    torque = a * (np.sin(phi) + c.harmonic_ratio * np.sin(2 * phi + c.harmonic_phase_rad))
    return TremorSignal(np.ascontiguousarray(torque.T), np.ascontiguousarray(f.T), np.ascontiguousarray(a.T))


def _noise(config: TremorConfig, t: np.ndarray, streams: list[np.random.Generator]) -> TremorSignal:
    dt = np.diff(t)
    if t.size < 2 or not np.allclose(dt, dt[0], rtol=1e-6, atol=0):
        raise ValueError("tremor kind 'noise': expected uniformly spaced tick times (at least 2)")
    fs = 1.0 / dt[0]
    lo, hi = config.band_hz
    if not hi < fs / 2:
        raise ValueError(f"tremor option 'band_hz' = {config.band_hz!r}: expected hi below the Nyquist "
                         f"frequency {fs / 2:g} Hz of the ticks")
    sos = scipy.signal.butter(4, [lo, hi], btype="bandpass", fs=fs, output="sos")
    impulse = scipy.signal.sosfilt(sos, np.r_[1.0, np.zeros(int(20 * fs / lo))])
    noise_gain = math.sqrt(float(np.sum(impulse**2)))  # RMS of the output for unit white input
    warm = int(round(_NOISE_WARMUP_S * fs))
    torque = np.empty((t.size, len(streams)))
    for b, rng in enumerate(streams):
        white = rng.standard_normal(warm + t.size)
        torque[:, b] = scipy.signal.sosfilt(sos, white)[warm:] * (config.amplitude_nm / noise_gain)
    return TremorSignal(torque, np.full_like(torque, np.nan),
                        np.full_like(torque, math.sqrt(2) * config.amplitude_nm))


def angle_to_torque(file_t, angle_rad, inertia, damping, stiffness, lowpass_hz) -> np.ndarray:
    """Equivalent wrist torque of a recorded angle: I·θ̈ + c·θ̇ + k·(θ − mean θ) on the file's samples,
    derivatives by central differences after a zero-phase 4th-order Butterworth low-pass."""
    fs = 1.0 / float(np.median(np.diff(file_t)))
    theta = np.asarray(angle_rad, dtype=float) - float(np.mean(angle_rad))
    if lowpass_hz < fs / 2:
        sos = scipy.signal.butter(4, lowpass_hz, fs=fs, output="sos")
        theta = scipy.signal.sosfiltfilt(sos, theta)
    vel = np.gradient(theta, file_t, edge_order=2)
    acc = np.gradient(vel, file_t, edge_order=2)
    return inertia * acc + damping * vel + stiffness * theta


def _replay(config: TremorConfig, t: np.ndarray, batch_size: int, base_dir) -> TremorSignal:
    data = read_csv_columns(config.path, (config.time_column, config.column), base_dir=base_dir)
    ft, values = data[config.time_column], data[config.column]
    if config.column == "angle_rad":
        values = angle_to_torque(ft, values, config.wrist_inertia_kg_m2, config.wrist_damping_nm_s_rad,
                                 config.wrist_stiffness_nm_rad, config.replay_lowpass_hz)
    torque = np.repeat(_interp_checked(ft, values, t, config.path)[:, None], batch_size, axis=1)
    nan = np.full_like(torque, np.nan)
    return TremorSignal(torque, nan, nan.copy())


def tremor_torque(config: TremorConfig, times_s, batch_size: int, seed: int | None = None, *,
                  streams=None, base_dir=None) -> TremorSignal:
    """The tremor torque (N·m) at the wrist at every tick time `times_s` (T,) for `batch_size` members.

    Member b uses the random stream (seed, b) (`member_rng`): independent members, and the same member is
    identical whatever the batch size. Or, instead of `seed`, `streams`: one `numpy.random.Generator` per
    member (batch_size of them, a ValueError otherwise), which member b draws from (and advances); e.g.
    ``[member_rng(s, 0) for s in seeds]`` gives member i the torque of `tremor_torque(config, times_s, 1,
    seeds[i])`. A replay draws nothing (the same trace for every member). `base_dir` resolves a relative
    replay path (the scenario's folder).
    """
    t = _check_times(times_s)
    if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
        raise ValueError(f"batch_size = {batch_size!r}: expected an integer >= 1")
    members = _member_streams(int(batch_size), seed, streams)
    if config.kind == "model":
        return _model(config, t, members)
    if config.kind == "noise":
        return _noise(config, t, members)
    return _replay(config, t, int(batch_size), base_dir)


# ----------------------------------------------------------------------------------------------------
# Voluntary motion


def min_jerk(s):
    """Minimum-jerk profile (Flash & Hogan 1985) on s ∈ [0, 1]: (position, d/ds, d²/ds²), clipped outside."""
    s = np.clip(s, 0.0, 1.0)
    pos = s**3 * (10 - 15 * s + 6 * s * s)
    vel = 30 * s * s * (1 - s) ** 2
    acc = 60 * s * (1 - s) * (1 - 2 * s)
    return pos, vel, acc


def _min_jerk_trajectory(c: VoluntaryConfig, t: np.ndarray):
    d = c.duration_s
    tau = t - c.start_s
    delta = c.end_rad - c.start_rad
    if c.dwell_s is None:
        p, v, _ = min_jerk(tau / d)
        return c.start_rad + delta * p, delta * v / d
    dwell = c.dwell_s
    period = 2 * (d + dwell)  # out, dwell at the end, back, dwell at the start
    if c.repeat:
        tau = np.where(tau > 0, np.mod(tau, period), tau)
    out_p, out_v, _ = min_jerk(tau / d)
    back_p, back_v, _ = min_jerk((tau - d - dwell) / d)
    return c.start_rad + delta * (out_p - back_p), delta * (out_v - back_v) / d


def voluntary_trajectory(config: VoluntaryConfig, times_s, *, base_dir=None):
    """(angle_rad (T,), velocity_rad_s (T,)): the voluntary target at every tick time."""
    c = config
    t = _check_times(times_s)
    if c.kind == "hold":
        return np.full(t.shape, c.angle_rad), np.zeros(t.shape)
    if c.kind == "sine":
        tau = np.maximum(t - c.start_s, 0.0)
        w = 2 * np.pi * c.frequency_hz
        on = t >= c.start_s
        return c.offset_rad + c.amplitude_rad * np.sin(w * tau), np.where(on, c.amplitude_rad * w * np.cos(w * tau), 0.0)
    if c.kind == "min_jerk":
        return _min_jerk_trajectory(c, t)
    data = read_csv_columns(c.path, (c.time_column, c.column), base_dir=base_dir)
    ft, angle = data[c.time_column], data[c.column]
    vel = np.gradient(angle, ft, edge_order=2)
    return _interp_checked(ft, angle, t, c.path), _interp_checked(ft, vel, t, c.path)


__all__ = [
    "DATA_DIR", "TREMOR_KINDS", "TremorConfig", "TremorSignal", "VOLUNTARY_KINDS", "VoluntaryConfig",
    "angle_to_torque", "member_rng", "min_jerk", "ou_process", "read_csv_columns", "resolve_path",
    "tremor_torque", "voluntary_trajectory",
]
