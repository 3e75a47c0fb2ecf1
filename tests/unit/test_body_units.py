"""Units of a Kinect bridge worked out from one frame: any standing child or adult in view,
sent in any unit, is read back in that unit and lands where it stands (metres)."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from animesh.devices import body_units

# A standing adult (metres, +Y up), joints: head, neck, torso, shoulders, elbows, hands, hips, knees, feet.
BODY = np.array([(0.0, 0.62, 0.0), (0.0, 0.42, 0.0), (0.0, 0.15, 0.0), (-0.2, 0.40, 0.0), (0.2, 0.40, 0.0),
                 (-0.43, 0.25, 0.05), (0.4, 0.22, 0.0), (-0.55, 0.05, 0.0), (0.5, 0.0, -0.05),
                 (-0.1, -0.05, 0.0), (0.1, -0.05, 0.0), (-0.12, -0.5, 0.02), (0.12, -0.5, 0.02),
                 (-0.13, -0.95, 0.05), (0.13, -0.95, 0.05)])
UPPER, LOWER = [0, 1], [2, 9, 10]


def send(unit, metres):
    """What a bridge sends for these camera-space metres."""
    if unit == "normalised":
        mm = 1000 * metres
        return np.stack([(1280 - mm[:, 0]) / 2560, (960 - mm[:, 1]) / 1920, mm[:, 2] * 7.8125 / 10000], axis=1)
    return metres / {"m": 1.0, "cm": 0.01, "mm": 0.001}[unit]


@settings(max_examples=200, deadline=None)
@given(unit=st.sampled_from(body_units.UNITS), size=st.floats(0.55, 1.15), x=st.floats(-1.0, 1.0),
       y=st.floats(-0.4, 0.6), depth=st.floats(0.9, 4.5), lean=st.floats(-0.3, 0.3))
def test_any_body_in_view_is_read_in_the_unit_it_was_sent_in(unit, size, x, y, depth, lean):
    c, s = np.cos(lean), np.sin(lean)
    turn = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # facing a little aside
    metres = size * BODY @ turn.T + (x, y, depth)
    raw = send(unit, metres).astype(np.float32).astype(np.float64)  # OSC floats are 32-bit
    found, how = body_units.detect(raw, raw[UPPER], raw[LOWER])
    assert found == unit, how
    np.testing.assert_allclose(body_units.to_metres(found, raw), metres, atol=2e-3)


def test_values_out_of_any_sensors_view_fit_no_unit_and_say_why():
    raw = BODY * 1e6 + (0, 0, 3e6)
    found, why = body_units.detect(raw, raw[UPPER], raw[LOWER])
    assert found is None and "fit no unit" in why and "as mm:" in why and "as normalised:" in why


def test_unit_names():
    assert body_units.parse_units(" Millimetres ") == "mm" and body_units.parse_units("normalized") == "normalised"
    assert body_units.parse_units("auto") == "auto"
    try:
        body_units.parse_units("inches")
    except ValueError as e:
        assert "m, cm, mm, normalised or auto" in str(e)
    else:
        raise AssertionError("inches accepted")
