"""drivers.settings: the one parser of the command line's name=value items."""

from __future__ import annotations

import pytest

from drivers.settings import parse_items, parse_settings
from drivers.virtual.faults import FaultPlan
from drivers.virtual.realism import Realism, realism_from_items


def test_items_split_on_commas_and_keep_their_order():
    got = parse_items(["a=1, b = x,", "c=3", "", "a=4"], "--opt")
    assert got == [("a", "1"), ("b", "x"), ("c", "3"), ("a", "4")]
    assert parse_items([], "--opt") == []


@pytest.mark.parametrize("option", ["--set", "--inject", "--realism"])
def test_a_part_without_equals_names_the_option_and_the_part(option):
    with pytest.raises(ValueError) as e:
        parse_items(["a=1,m_c"], option)
    assert str(e.value) == f"{option} item 'm_c' needs the form name=value"


def test_settings_are_typed_as_the_dataclass_fields():
    changes = parse_settings(Realism, ["switch_bounces=2,can_latency_s=5e-4"], "--realism")
    assert changes == {"switch_bounces": 2, "can_latency_s": 5e-4}
    assert type(changes["switch_bounces"]) is int and type(changes["can_latency_s"]) is float
    with pytest.raises(
        ValueError, match=r"^--inject: unknown setting 'nonsense'; choose from drop"
    ):
        parse_settings(FaultPlan, ["nonsense=1"], "--inject")
    with pytest.raises(ValueError, match=r"^--realism switch_bounces='1.5' is not a number$"):
        parse_settings(Realism, ["switch_bounces=1.5"], "--realism")


def test_realism_items():
    r = realism_from_items(["switch_bounces=0,can_latency_s=5e-4", "force_limit_n=inf"])
    assert (r.switch_bounces, r.can_latency_s, r.force_limit_n) == (0, 5e-4, float("inf"))
    with pytest.raises(ValueError, match="not a number"):
        realism_from_items(["switch_bounces=x"])
    base = Realism(watchdog_s=0.25)
    assert realism_from_items(None, base) == base
    assert realism_from_items(["can_latency_s=0"], base).watchdog_s == 0.25
