"""Performer colours that show on their creature: WCAG 2 contrast ratios of the faintest
choosing tint against the creature's material colour."""
from __future__ import annotations

import pytest

from animesh.app.kiosk.colours import contrast_ratio, material_colour, pick_colour, tint_contrast
from animesh.app.kiosk.config import DEFAULT_COLOURS, config_from_dict
from animesh.scenes.loaders import load_target


def test_contrast_ratio_is_wcag_2():
    # The definition's fixed points: black on white is 21:1, a colour on itself 1:1.
    assert contrast_ratio((0, 0, 0), (1, 1, 1)) == pytest.approx(21.0)
    assert contrast_ratio((1, 1, 1), (0, 0, 0)) == pytest.approx(21.0)
    assert contrast_ratio((0.3, 0.6, 0.2), (0.3, 0.6, 0.2)) == pytest.approx(1.0)
    # #777777 on white: 4.48:1 (the WCAG examples' borderline grey).
    assert contrast_ratio((0x77 / 255,) * 3, (1, 1, 1)) == pytest.approx(4.48, abs=0.01)


def test_on_the_red_squid_no_green_that_reads_olive():
    squid = material_colour(load_target("squid"))
    assert squid[0] > squid[1] > 0.4 and squid[0] > squid[2]  # a red-orange creature
    colours = config_from_dict({}).kiosk.colours
    green = colours[DEFAULT_COLOURS.index("#2fd05a")]
    assert tint_contrast(green, squid) < 1.3              # green blended into red: olive, barely seen
    first = pick_colour(colours, set(), squid)
    second = pick_colour(colours, {first}, squid)
    assert green not in (first, second)
    assert tint_contrast(first, squid) >= 1.3 and tint_contrast(second, squid) >= 1.3
    assert first != second


def test_a_grey_creature_keeps_the_config_order_and_none_left_gives_the_best():
    grey = (0.78, 0.74, 0.70)
    colours = [(47, 125, 255), (47, 208, 90)]
    assert pick_colour(colours, set(), grey) == colours[0]
    # Nothing passes on a creature of the colours' own shade: the best one that is free.
    same = (47 / 255, 125 / 255, 1.0)
    assert pick_colour([(47, 125, 255), (255, 255, 255)], set(), same) == (255, 255, 255)
