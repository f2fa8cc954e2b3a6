"""Units of recorded channels and their conversion to SI.

Accelerations are stored in m/s^2. A recording may say ``g``, ``mg``, ``m/s^2`` (also spelt
``m/s2``, ``m/s²``, ``m s^-2``), ``cm/s^2`` (Gal), ``mm/s^2``, ``in/s^2`` or ``ft/s^2``; each
is converted with an exact factor (standard gravity g0 = 9.80665 m/s^2). Voltages (``V``,
``mV``) are not accelerations: on a channel whose campaign entry declares
``sensitivity_mv_per_g`` they are converted through it (a = 1000 u / S x g0 for u in V); on a
channel of role ``other`` they are kept in V with a warning; on an acceleration channel without
a sensitivity the ingest stops and says how to fix it. Forces (N, kN, lbf) and other quantities
are accepted only on ``other`` channels, converted to their SI unit.

A ``length`` channel (a cable-length sensor: draw-wire potentiometer or encoder) is stored in m.
It accepts lengths (m, cm, mm, um, in), or volts through the campaign entry's
``sensitivity_v_per_m`` and ``offset_v`` (l = (u - offset_v) / sensitivity_v_per_m); an
acceleration or any other quantity on it is an error.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from pipeline.errors import DataError

STANDARD_GRAVITY_M_S2 = 9.80665
ACCEL_SI = "m/s^2"
ACCELERATION_ROLES = ("table", "frame", "pendulum")
LENGTH_ROLE = "length"
LENGTH_SI = "m"


@dataclass(frozen=True)
class Unit:
    """A recognised unit: its canonical spelling, quantity, SI unit and factor to SI."""

    symbol: str
    quantity: str
    si: str
    factor: float


_UNITS = (
    Unit("m/s^2", "acceleration", ACCEL_SI, 1.0),
    Unit("g", "acceleration", ACCEL_SI, STANDARD_GRAVITY_M_S2),
    Unit("mg", "acceleration", ACCEL_SI, STANDARD_GRAVITY_M_S2 * 1e-3),
    Unit("cm/s^2", "acceleration", ACCEL_SI, 1e-2),
    Unit("mm/s^2", "acceleration", ACCEL_SI, 1e-3),
    Unit("in/s^2", "acceleration", ACCEL_SI, 0.0254),
    Unit("ft/s^2", "acceleration", ACCEL_SI, 0.3048),
    Unit("V", "voltage", "V", 1.0),
    Unit("mV", "voltage", "V", 1e-3),
    Unit("N", "force", "N", 1.0),
    Unit("kN", "force", "N", 1e3),
    Unit("lbf", "force", "N", 4.4482216152605),
    Unit("m", "length", "m", 1.0),
    Unit("cm", "length", "m", 1e-2),
    Unit("mm", "length", "m", 1e-3),
    Unit("um", "length", "m", 1e-6),
    Unit("in", "length", "m", 0.0254),
    Unit("s", "time", "s", 1.0),
    Unit("ms", "time", "s", 1e-3),
    Unit("us", "time", "s", 1e-6),
    Unit("ns", "time", "s", 1e-9),
    Unit("min", "time", "s", 60.0),
    Unit("h", "time", "s", 3600.0),
)

# Spellings met in real files (lower-cased, spaces removed) -> canonical symbol.
_ALIASES = {
    "m/s^2": "m/s^2",
    "m/s2": "m/s^2",
    "m/s**2": "m/s^2",
    "m/s/s": "m/s^2",
    "ms^-2": "m/s^2",
    "m*s^-2": "m/s^2",
    "m.s^-2": "m/s^2",
    "m/sec^2": "m/s^2",
    "m/sec2": "m/s^2",
    "mps2": "m/s^2",
    "g": "g",
    "gn": "g",
    "g0": "g",
    "mg": "mg",
    "cm/s^2": "cm/s^2",
    "cm/s2": "cm/s^2",
    "gal": "cm/s^2",
    "mm/s^2": "mm/s^2",
    "mm/s2": "mm/s^2",
    "in/s^2": "in/s^2",
    "in/s2": "in/s^2",
    "ips2": "in/s^2",
    "ft/s^2": "ft/s^2",
    "ft/s2": "ft/s^2",
    "v": "V",
    "volt": "V",
    "volts": "V",
    "mv": "mV",
    "millivolt": "mV",
    "millivolts": "mV",
    "n": "N",
    "newton": "N",
    "newtons": "N",
    "kn": "kN",
    "lbf": "lbf",
    "lb": "lbf",
    "lbs": "lbf",
    "pound": "lbf",
    "pounds": "lbf",
    "m": "m",
    "metre": "m",
    "metres": "m",
    "meter": "m",
    "meters": "m",
    "cm": "cm",
    "mm": "mm",
    "um": "um",
    "µm": "um",
    "micron": "um",
    "in": "in",
    "inch": "in",
    "inches": "in",
    "s": "s",
    "sec": "s",
    "second": "s",
    "seconds": "s",
    "ms": "ms",
    "msec": "ms",
    "us": "us",
    "µs": "us",
    "μs": "us",
    "usec": "us",
    "ns": "ns",
    "min": "min",
    "minutes": "min",
    "h": "h",
    "hr": "h",
    "hours": "h",
}
_BY_SYMBOL = {u.symbol: u for u in _UNITS}


def _normalise(text: str) -> str:
    t = text.strip().lower().replace(" ", "").replace("·", "*")
    t = t.replace("⁻²", "^-2").replace("²", "^2").replace("^{2}", "^2").replace("^(-2)", "^-2")
    return t


def parse_unit(text: str | None) -> Unit | None:
    """The unit a label names, or None when the label is empty or not recognised.

    ``mg`` is milli-g (as accelerometer data sheets use it), never milligram.
    """
    if text is None or not text.strip():
        return None
    symbol = _ALIASES.get(_normalise(text))
    return None if symbol is None else _BY_SYMBOL[symbol]


def known_units() -> str:
    """The canonical unit symbols, for error messages."""
    return ", ".join(u.symbol for u in _UNITS)


_SUFFIX = re.compile(r"^(?P<base>.*?)\s*(?:\((?P<p>[^()]*)\)|\[(?P<b>[^\[\]]*)\])\s*$")


def split_unit_suffix(name: str) -> tuple[str, str | None]:
    """Split ``"Acceleration (m/s^2)"`` or ``"a [g]"`` into base name and unit text.

    The suffix is taken as a unit only when :func:`parse_unit` recognises it, so
    ``"Excitation (Trigger)"`` keeps its name whole.
    """
    match = _SUFFIX.match(name)
    if match:
        unit_text = match.group("p") if match.group("p") is not None else match.group("b")
        if parse_unit(unit_text) is not None and match.group("base"):
            return match.group("base"), unit_text.strip()
    return name, None


@dataclass(frozen=True)
class Conversion:
    """Channel data converted to SI, with what was done."""

    values: np.ndarray
    unit: str
    source_unit: str
    warnings: tuple[str, ...] = ()


def to_si(
    values: np.ndarray,
    unit_text: str,
    *,
    role: str,
    sensitivity_mv_per_g: float | None = None,
    where: str = "",
    sensitivity_v_per_m: float | None = None,
    offset_v: float = 0.0,
    channel: str = "CHANNEL",
) -> Conversion:
    """Convert a channel's values from ``unit_text`` to SI, following the module's rules.

    ``where`` names the file and column for messages, ``channel`` the campaign's channel in
    their fixes. Raises DataError for an unknown unit or
    one that cannot be an acceleration on an acceleration channel (or a length on a length
    channel).
    """
    unit = parse_unit(unit_text)
    if unit is None:
        raise DataError(
            f"{where}: unit {unit_text!r} is not known; known units: {known_units()}. "
            f'Give the right one with the run\'s units = {{ {channel} = "UNIT" }} or '
            f"--unit {channel}=UNIT"
        )
    data = np.asarray(values, dtype=np.float64)
    if role == LENGTH_ROLE:
        return _length_to_si(data, unit, unit_text, sensitivity_v_per_m, offset_v, where, channel)
    accel = role in ACCELERATION_ROLES
    if unit.quantity == "acceleration":
        return Conversion(_scale(data, unit.factor), ACCEL_SI, unit_text)
    if unit.quantity == "voltage" and sensitivity_mv_per_g:
        factor = unit.factor * 1e3 / sensitivity_mv_per_g * STANDARD_GRAVITY_M_S2
        note = (
            f"{where}: converted from {unit_text} to m/s^2 through the campaign's sensitivity "
            f"of {sensitivity_mv_per_g:g} mV/g"
        )
        return Conversion(data * factor, ACCEL_SI, unit_text, (note,))
    if accel:
        fix = (
            "declare sensitivity_mv_per_g for this channel in the campaign"
            if unit.quantity == "voltage"
            else "map this channel to a column that holds an acceleration"
        )
        raise DataError(
            f"{where}: unit {unit_text!r} ({unit.quantity}) cannot be an acceleration on a "
            f"{role} channel; {fix}, or, if the values already are accelerations, give the "
            f'run units = {{ {channel} = "g" }} (or "m/s^2"; --unit {channel}=g on the command '
            "line)"
        )
    note = f"{where}: kept as {unit.quantity} in {unit.si}, not an acceleration"
    return Conversion(_scale(data, unit.factor), unit.si, unit_text, (note,))


def _scale(data: np.ndarray, factor: float) -> np.ndarray:
    return data if factor == 1.0 else data * factor


def _length_to_si(
    data: np.ndarray,
    unit: Unit,
    unit_text: str,
    sensitivity_v_per_m: float | None,
    offset_v: float,
    where: str,
    channel: str = "CHANNEL",
) -> Conversion:
    """A length channel's values in m (see the module docstring)."""
    if unit.quantity == "length":
        return Conversion(_scale(data, unit.factor), LENGTH_SI, unit_text)
    if unit.quantity == "voltage" and sensitivity_v_per_m:
        volts = _scale(data, unit.factor)
        note = (
            f"{where}: converted from {unit_text} to m through the campaign's "
            f"sensitivity_v_per_m = {sensitivity_v_per_m:g} and offset_v = {offset_v:g}"
        )
        return Conversion((volts - offset_v) / sensitivity_v_per_m, LENGTH_SI, unit_text, (note,))
    fix = (
        "declare sensitivity_v_per_m (and offset_v) for this channel in the campaign"
        if unit.quantity == "voltage"
        else "map this channel to the column of the cable-length sensor"
    )
    raise DataError(
        f"{where}: unit {unit_text!r} ({unit.quantity}) cannot be a cable length on a length "
        f"channel; {fix}, or, if the values already are lengths, give the run "
        f'units = {{ {channel} = "m" }} (or "mm"; --unit {channel}=m on the command line)'
    )
