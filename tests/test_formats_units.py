"""Units: spellings, exact SI factors, voltages through a sensitivity, refusals."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import DataError
from pipeline.units import STANDARD_GRAVITY_M_S2, parse_unit, split_unit_suffix, to_si


@pytest.mark.parametrize(
    ("text", "factor"),
    [
        ("g", 9.80665),
        ("G", 9.80665),
        ("mg", 9.80665e-3),
        ("m/s^2", 1.0),
        ("m/s2", 1.0),
        ("m/s²", 1.0),
        ("m s^-2", 1.0),
        ("m·s⁻²", 1.0),
        ("mm/s^2", 1e-3),
        ("cm/s^2", 1e-2),
        ("Gal", 1e-2),
        ("in/s^2", 0.0254),
        ("ft/s^2", 0.3048),
    ],
)
def test_accelerations_convert_exactly(text: str, factor: float) -> None:
    conv = to_si(np.array([1.0, -2.0]), text, role="frame")
    np.testing.assert_array_equal(conv.values, np.array([1.0, -2.0]) * factor)
    assert conv.unit == "m/s^2" and conv.source_unit == text and conv.warnings == ()


def test_voltage_through_the_sensitivity() -> None:
    conv = to_si(np.array([0.1, -0.05]), "V", role="table", sensitivity_mv_per_g=100.0, where="f")
    np.testing.assert_allclose(conv.values, [STANDARD_GRAVITY_M_S2, -0.5 * STANDARD_GRAVITY_M_S2])
    assert conv.unit == "m/s^2"
    assert conv.warnings == (
        "f: converted from V to m/s^2 through the campaign's sensitivity of 100 mV/g",
    )
    mv = to_si(np.array([100.0]), "mV", role="table", sensitivity_mv_per_g=100.0)
    np.testing.assert_allclose(mv.values, [STANDARD_GRAVITY_M_S2])


def test_voltage_on_an_acceleration_channel_without_sensitivity_is_refused() -> None:
    with pytest.raises(DataError) as err:
        to_si(
            np.ones(2),
            "Volts",
            role="frame",
            where="rec.tdms: column 'x' (channel frame)",
            channel="frame",
        )
    assert str(err.value) == (
        "rec.tdms: column 'x' (channel frame): unit 'Volts' (voltage) cannot be an acceleration "
        "on a frame channel; declare sensitivity_mv_per_g for this channel in the campaign, or, "
        'if the values already are accelerations, give the run units = { frame = "g" } (or '
        '"m/s^2"; --unit frame=g on the command line)'
    )


def test_other_quantities_only_on_other_channels() -> None:
    conv = to_si(np.array([2.0]), "Pounds", role="other", where="f")
    np.testing.assert_allclose(conv.values, [2 * 4.4482216152605])
    assert conv.unit == "N" and conv.warnings == ("f: kept as force in N, not an acceleration",)
    volts = to_si(np.array([2.0]), "V", role="other", where="f")
    assert volts.unit == "V" and volts.warnings == ("f: kept as voltage in V, not an acceleration",)
    with pytest.raises(DataError, match=r"unit 'N' \(force\) cannot be an acceleration"):
        to_si(np.ones(1), "N", role="table")


def test_unknown_unit_is_refused_with_the_known_ones() -> None:
    with pytest.raises(DataError, match=r"^f: unit 'furlong/s\^2' is not known; known units: m/s"):
        to_si(np.ones(1), "furlong/s^2", role="frame", where="f")


def test_parse_and_split() -> None:
    assert parse_unit("") is None and parse_unit(None) is None and parse_unit("bogus") is None
    assert parse_unit(" Volts ").symbol == "V"
    assert split_unit_suffix("Acceleration (m/s^2)") == ("Acceleration", "m/s^2")
    assert split_unit_suffix("a[g]") == ("a", "g")
    assert split_unit_suffix("(g)") == ("(g)", None)
    assert split_unit_suffix("Response (Trigger)") == ("Response (Trigger)", None)
