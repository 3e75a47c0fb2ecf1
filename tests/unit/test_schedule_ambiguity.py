"""The scheduler uses what systems declare: two systems of a stage that touch the same data,
one writing it, with no order between them, refuse to build (as bevy reports ambiguities)."""
import pytest

from animesh.engine.schedule import AmbiguousOrder, Schedule
from animesh.systems import match_system as ms
from animesh.systems import puppet


def _noop(world):
    pass


def _schedule(*systems):
    s = Schedule()
    for name, kw in systems:
        s.add(_noop, "fixed", name=name, **kw)
    return s


def test_a_writer_and_a_reader_of_one_table_without_an_order_is_an_error_naming_both():
    s = _schedule(("pose", {"writes": ("joints.animation",)}), ("draw", {"reads": ("joints",)}))
    with pytest.raises(AmbiguousOrder, match=r"'draw' and 'pose'.*joints\.animation"):
        s.order("fixed")


def test_two_writers_of_one_resource_are_ambiguous_and_an_order_through_a_third_resolves_it():
    s = _schedule(("a", {"writes": ("timeline",)}), ("b", {"writes": ("timeline",)}))
    with pytest.raises(AmbiguousOrder, match="timeline"):
        s.order("fixed")
    s = _schedule(("a", {"writes": ("timeline",)}), ("m", {"after": ("a",)}),
                  ("b", {"after": ("m",), "writes": ("timeline",)}))
    assert [x.name for x in s.order("fixed")] == ["a", "m", "b"]


def test_readers_only_and_different_columns_are_not_ambiguous():
    s = _schedule(("a", {"reads": ("joints", "clock")}), ("b", {"reads": ("joints", "clock")}),
                  ("c", {"writes": ("joints.world_pos",)}), ("d", {"writes": ("joints.display_pos",)}))
    with pytest.raises(AmbiguousOrder):  # but c writes a column a and b read
        s.order("fixed")
    s = _schedule(("c", {"writes": ("joints.world_pos",)}), ("d", {"writes": ("joints.display_pos",)}),
                  ("e", {"reads": ("clock",)}))
    assert [x.name for x in s.order("fixed")] == ["c", "d", "e"]


def test_systems_of_different_stages_never_conflict():
    s = Schedule()
    s.add(_noop, "fixed", name="pose", writes=("joints",))
    s.add(_noop, "interpolate", name="blend", writes=("joints",))
    assert [x.name for x in s.order("interpolate")] == ["blend"]


def test_the_puppet_schedule_with_matching_builds_and_orders_record_before_retarget():
    s = puppet.puppet_schedule(with_skin=True)
    ms.add_matching(s)
    fixed = [x.name for x in s.order("fixed")]
    assert fixed.index("record") < fixed.index("retarget") < fixed.index("fk")
    assert "record" in s.systems["retarget"].after  # said, not the luck of the names
