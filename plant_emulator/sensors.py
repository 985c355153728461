"""Sensor models: what the ECU's sensors report of the plant's true states.

Per measured signal (``omega_e``, ``omega_c``, ``omega_w`` [rad/s], ``x_c`` [m], ``p_a`` [Pa],
``engine_torque`` [N*m]), in this order:

1. the speeds from a **toothed wheel** (``teeth`` > 0): the speed is the angle between the last two tooth
   edges over their time difference, the edge times on a timer of ``edge_resolution_s``; a wheel with
   ``missing_teeth`` (60-2: 60 and 2) has a gap across which the reading is older; with no edge for
   ``timeout_s`` the reading is 0 (a wheel at rest gives no edges). The sensor is taken as direction-sensing
   (the sign is that of the last edge's motion);
2. a first-order **lag** ``lag_s`` (the engine torque: the engine controller's estimate, not the truth);
3. **gain and offset errors**: ``(1 + gain_error) * x + offset``;
4. white Gaussian **noise** of ``noise_sd``;
5. **quantisation** to ``resolution``;
6. a **transport delay** ``delay_s``, in whole bus cycles.

All values are SI (rad/s, m, Pa, N*m, s). Each signal draws its noise from its own generator seeded with
``(seed, the signal's name)``, so a run is reproducible and one signal's settings do not move another's
noise. A spec without any signal table is ideal: the plant then hands over its true values untouched.

Configuration: a ``[sensors]`` table (plant.toml, a scenario, or a named set in ``data/sensors/``), with an
optional ``preset`` (a named set or a TOML path) that the table's own entries refine::

    [sensors]
    preset = "realistic"
    seed = 3
    [sensors.omega_e]
    noise_sd = 1.0
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import zlib
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

SIGNALS: tuple[str, ...] = ("omega_e", "omega_c", "omega_w", "x_c", "p_a", "engine_torque")
SPEEDS: tuple[str, ...] = ("omega_e", "omega_c", "omega_w")
_WHEEL_KEYS = ("teeth", "missing_teeth", "edge_resolution_s", "timeout_s")


class SensorSpecError(ValueError):
    """A sensor table is invalid; the message is one line naming the file, the key and the fix."""


@dataclass(frozen=True)
class SignalSensor:
    """One sensor; the defaults are ideal. Units are the signal's SI unit unless said."""

    noise_sd: float = 0.0  #: standard deviation of white Gaussian noise
    resolution: float = 0.0  #: quantisation step (0: none)
    gain_error: float = 0.0  #: relative gain error, 1 (0.02: reads 2 % high)
    offset: float = 0.0  #: offset error
    delay_s: float = 0.0  #: s, transport delay (rounded to whole bus cycles)
    lag_s: float = 0.0  #: s, first-order lag time constant
    teeth: int = 0  #: speeds: teeth per revolution of the toothed wheel (0: the true speed)
    missing_teeth: int = 0  #: speeds: teeth missing in the gap (2 for a 60-2 wheel)
    edge_resolution_s: float = 0.0  #: s, speeds: timer resolution of the edge times
    timeout_s: float = 0.05  #: s, speeds: no edge for this long reads 0

    @property
    def ideal(self) -> bool:
        return self == SignalSensor()


@dataclass(frozen=True)
class SensorSpec:
    """The sensors of every measured signal (absent: ideal) and the noise seed."""

    seed: int = 0
    signals: tuple[tuple[str, SignalSensor], ...] = ()
    source: str = field(default="ideal", compare=False)

    @property
    def ideal(self) -> bool:
        return all(s.ideal for _, s in self.signals)

    def describe(self) -> dict[str, Any]:
        """Where the spec came from, its seed and every non-ideal signal's settings (for run info)."""
        return {
            "source": self.source,
            "seed": self.seed,
            "signals": {
                n: {k: v for k, v in dataclasses.asdict(s).items() if v != getattr(SignalSensor(), k)}
                for n, s in self.signals
            },
        }

    def sensor(self, name: str) -> SignalSensor:
        return dict(self.signals).get(name, SignalSensor())

    @classmethod
    def from_mapping(cls, table: Any, where: str, base: SensorSpec | None = None) -> SensorSpec:
        """A spec from a ``[sensors]`` table: ``base`` (or the table's ``preset``, else ideal) refined by the
        table's entries. Raises :class:`SensorSpecError` with one line naming ``where`` and the key."""
        if not isinstance(table, Mapping):
            raise SensorSpecError(f"{where}: sensors: not a table; write [sensors] with [sensors.<signal>] tables")
        if "preset" in table:
            base = load_sensor_set(_str(table["preset"], f"{where} [sensors] preset"), where)
        spec = base or SensorSpec()
        seed = table.get("seed", spec.seed)
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise SensorSpecError(f"{where} [sensors] seed: {seed!r} is not an integer; give e.g. seed = 1")
        signals = dict(spec.signals)
        for key, value in table.items():
            if key in ("preset", "seed"):
                continue
            if key not in SIGNALS:
                raise SensorSpecError(f"{where} [sensors] {key}: unknown signal; use one of {', '.join(SIGNALS)}")
            signals[key] = _signal(value, signals.get(key, SignalSensor()), f"{where} [sensors.{key}]", key)
        kept = tuple((n, signals[n]) for n in SIGNALS if n in signals and not signals[n].ideal)
        return cls(int(seed), kept, where if table else spec.source)


def _str(v: Any, where: str) -> str:
    if not isinstance(v, str) or not v:
        raise SensorSpecError(f"{where}: {v!r} is not a name; give a named set ({', '.join(sensor_sets())}) or a path")
    return v


def _signal(table: Any, base: SignalSensor, where: str, name: str) -> SignalSensor:
    """One signal's table over ``base``: known keys, finite numbers, each in its range."""
    if not isinstance(table, Mapping):
        raise SensorSpecError(f"{where}: not a table; write e.g. noise_sd = 0.5 under it")
    known = {f.name: f for f in dataclasses.fields(SignalSensor)}
    values: dict[str, Any] = {}
    for key, v in table.items():
        if key not in known:
            raise SensorSpecError(f"{where} {key}: unknown key; use one of {', '.join(known)}")
        if key in _WHEEL_KEYS and name not in SPEEDS:
            raise SensorSpecError(f"{where} {key}: a toothed-wheel key on a signal that is not a speed; remove it")
        integral = known[key].type == "int"
        if isinstance(v, bool) or not isinstance(v, int | float) or (integral and not isinstance(v, int)):
            kind = "an integer" if integral else "a number"
            raise SensorSpecError(f"{where} {key}: {v!r} is not {kind}")
        if not math.isfinite(v) or (key not in ("gain_error", "offset") and v < 0):
            raise SensorSpecError(f"{where} {key}: {v!r} must be finite and >= 0")
        if key == "gain_error" and not -0.5 <= v <= 0.5:
            raise SensorSpecError(f"{where} {key}: {v!r} is outside [-0.5, 0.5] (a relative error)")
        values[key] = v
    out = dataclasses.replace(base, **values)
    if out.teeth and not 0 <= out.missing_teeth < out.teeth // 2:
        raise SensorSpecError(f"{where} missing_teeth: {out.missing_teeth} must be below half of teeth = {out.teeth}")
    if out.teeth and out.timeout_s <= 0.0:
        raise SensorSpecError(f"{where} timeout_s: must be > 0 with a toothed wheel")
    return out


def file_sensors(path: str | Path) -> SensorSpec:
    """The ``[sensors]`` table of a parameter file (plant.toml), ideal where it has none."""
    p = Path(path)
    try:
        table = tomllib.loads(p.read_text()).get("sensors")
    except (OSError, tomllib.TOMLDecodeError):
        return SensorSpec()  # load_params has reported an unreadable file already
    return SensorSpec() if table is None else SensorSpec.from_mapping(table, str(p))


def sensors_dir() -> Path:
    return Path(__file__).resolve().parent / "data" / "sensors"


def sensor_sets() -> list[str]:
    """The named sensor sets that ship (``data/sensors/*.toml``)."""
    return sorted(p.stem for p in sensors_dir().glob("*.toml"))


def load_sensor_set(name_or_path: str | Path, where: str = "--sensors") -> SensorSpec:
    """A named set (``realistic``, ``ideal``) or a TOML file with a ``[sensors]`` table."""
    p = Path(name_or_path)
    if p.suffix != ".toml":
        p = sensors_dir() / f"{name_or_path}.toml"
        if not p.exists():
            raise SensorSpecError(f"{where}: no sensor set {name_or_path!r}; use one of {', '.join(sensor_sets())}")
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise SensorSpecError(f"{where}: sensor file {p} not found; give an existing TOML path") from None
    except tomllib.TOMLDecodeError as exc:
        raise SensorSpecError(f"{where}: sensor file {p} is not valid TOML ({exc})") from None
    if "sensors" not in data:
        raise SensorSpecError(f"{where}: sensor file {p} has no [sensors] table")
    table = dict(data["sensors"])
    if table.get("preset") in (name_or_path, p.stem):
        raise SensorSpecError(f"{p} [sensors] preset: names the file itself")
    spec = SensorSpec.from_mapping(table, str(p))
    return dataclasses.replace(spec, source=str(p))


def add_sensors_option(parser: Any, note: str = "") -> None:
    """The ``--sensors NAME|FILE`` option (into ``args.sensors``) as every command spells it."""
    parser.add_argument(
        "--sensors",
        metavar="NAME|FILE",
        default=None,
        help=f"sensor models: a named set ({', '.join(sensor_sets())}) or a TOML file with a [sensors] table, "
        f"instead of the scenario's or plant.toml's [sensors] (default: ideal sensors{note}; see docs/plant.md)",
    )


class _Wheel:
    """A toothed wheel and its edge timer: the speed from the last two edges (see the module docstring)."""

    def __init__(self, s: SignalSensor, omega0: float) -> None:
        self.s, self.pitch = s, 2.0 * math.pi / s.teeth
        self.theta, self.n = 0.0, 0  # angle [rad]; index of the tooth boundary at or below it
        self.t_last, self.n_last = 0.0, 0  # an edge at t = 0, the wheel turning at omega0 before it
        self.t_prev, self.n_prev = 0.0, 0
        self.reading = omega0

    def _has_edge(self, n: int) -> bool:
        return n % self.s.teeth < self.s.teeth - self.s.missing_teeth

    def advance(self, t0: float, dt: float, w0: float, w1: float) -> float:
        """Turn the wheel over [t0, t0 + dt] (speed linear from w0 to w1); the reading at t0 + dt."""
        th0, th1 = self.theta, self.theta + 0.5 * (w0 + w1) * dt
        n1 = math.floor(th1 / self.pitch)
        step = 1 if n1 > self.n else -1
        while n1 != self.n:
            n = self.n + step if step > 0 else self.n  # the boundary crossed next
            self.n += step
            if not self._has_edge(n):
                continue
            t = t0 + dt * (n * self.pitch - th0) / (th1 - th0)
            if self.s.edge_resolution_s > 0.0:
                t = math.floor(t / self.s.edge_resolution_s) * self.s.edge_resolution_s
            self.t_prev, self.n_prev, self.t_last, self.n_last = self.t_last, self.n_last, t, n
            span = self.t_last - self.t_prev
            if n != self.n_prev and span > 0.0:
                self.reading = (n - self.n_prev) * self.pitch / span
        self.theta = th1
        return 0.0 if t0 + dt - self.t_last > self.s.timeout_s else self.reading


class _Channel:
    """One signal's sensor chain with its state: wheel, lag, noise generator, delay line."""

    def __init__(self, name: str, s: SignalSensor, seed: int, value0: float, dt: float) -> None:
        self.s = s
        self.wheel = _Wheel(s, value0) if s.teeth else None
        self.lagged = value0
        self.rng = np.random.default_rng([seed, zlib.crc32(name.encode())])
        n = round(s.delay_s / dt)
        self.line: deque[float] = deque([self._out(value0, draw=False)] * n, maxlen=n) if n else deque()

    def _out(self, x: float, draw: bool = True, still: bool = False) -> float:
        """Gain, offset, noise (not on a wheel that gives no edges: it reads exactly 0), quantisation."""
        s = self.s
        y = (1.0 + s.gain_error) * x + s.offset
        if s.noise_sd > 0.0 and draw:
            e = s.noise_sd * float(self.rng.standard_normal())  # drawn every cycle: the stream stays aligned
            y += 0.0 if still else e
        if s.resolution > 0.0:
            y = round(y / s.resolution) * s.resolution
        return y

    def sample(self, t0: float, dt: float, before: float, now: float) -> float:
        """The reading at t0 + dt, the true value having gone from ``before`` to ``now`` over the cycle."""
        x = self.wheel.advance(t0, dt, before, now) if self.wheel is not None else now
        if self.s.lag_s > 0.0:
            self.lagged += (x - self.lagged) * dt / (self.s.lag_s + dt)  # backward Euler
            x = self.lagged
        y = self._out(x, still=self.wheel is not None and x == 0.0)
        if not self.line.maxlen:
            return y
        out = self.line[0]
        self.line.append(y)
        return out


class Sensors:
    """The sensor chains of one plant run: :meth:`sample` once per cycle with the true values."""

    def __init__(self, spec: SensorSpec, initial: Mapping[str, float], dt: float) -> None:
        self.spec = spec
        self._true = dict(initial)
        self._channels = {
            n: _Channel(n, s, spec.seed, initial[n], dt) for n, s in spec.signals if not s.ideal and n in initial
        }
        self.readings = {n: c._out(initial[n], draw=False) for n, c in self._channels.items()}

    def sample(self, t0: float, dt: float, true: Mapping[str, float]) -> dict[str, float]:
        """Advance every chain over [t0, t0 + dt] to the true values at its end; the readings of the
        measured signals."""
        for name, ch in self._channels.items():
            self.readings[name] = ch.sample(t0, dt, self._true[name], true[name])
        self._true = dict(true)
        return self.readings
