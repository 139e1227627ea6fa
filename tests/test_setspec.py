"""``--set`` parsing: slot -> source mapping, validation, canonical labels."""
import pytest

from cosim.master.errors import CosimError
from cosim.study.setspec import SLOTS, SetSpec, parse_set_spec, parse_set_specs


def test_base_set_fills_every_slot():
    spec = parse_set_spec("pi")
    assert spec.sources() == {"kpe2": "pi", "kvdc": "pi", "damping": "pi"}
    assert spec.active_slots == SLOTS and spec.label == "pi" and spec.sets_used == ("pi",)


def test_mixed_slots_and_off():
    spec = parse_set_spec(" kpe2 = pi , kvdc=published, damping=off ")
    assert spec.sources() == {"kpe2": "pi", "kvdc": "published", "damping": None}
    assert spec.active_slots == ("kpe2", "kvdc")
    assert spec.sets_used == ("pi", "published")
    assert spec.label == "kpe2=pi,kvdc=published,damping=off"
    assert spec.slug == "kpe2-pi_kvdc-published_damping-off"


def test_base_with_overrides():
    spec = parse_set_spec("mu,damping=off")
    assert spec == SetSpec("mu", "mu", None) and spec.label == "mu,damping=off"
    assert parse_set_spec("pi,kvdc=published").sources() == {"kpe2": "pi", "kvdc": "published", "damping": "pi"}
    assert parse_set_spec("off").active_slots == () and parse_set_spec("off").label == "off"
    assert parse_set_spec("off,damping=pi") == SetSpec.single_loop("damping", "pi")


@pytest.mark.parametrize(
    "text",
    ["pi", "off", "mu,damping=off", "kpe2=pi,kvdc=published,damping=off", "kpe2=off,kvdc=mu,damping=off",
     "published,kpe2=mu", "kpe2=pi,kvdc=pi,damping=mu"],
)
def test_label_round_trips(text):
    spec = parse_set_spec(text)
    assert parse_set_spec(spec.label) == spec


def test_single_loop_rows():
    assert SetSpec.single_loop("kvdc", "pi").sources() == {"kpe2": None, "kvdc": "pi", "damping": None}
    assert SetSpec.single_loop("kvdc", "pi").label == "kpe2=off,kvdc=pi,damping=off"


@pytest.mark.parametrize(
    "text, message",
    [
        ("robust", r"unknown controller set 'robust'; sets: published, pi, mu, or 'off'"),
        ("kpe2=pid,kvdc=pi,damping=pi", r"'pid' for slot 'kpe2'"),
        ("pi,plant=off", r"unknown controller slot 'plant' \(the plant is always there\)"),
        ("pi,kvcd=mu", r"unknown controller slot 'kvcd'; slots: kpe2, kvdc, damping"),
        ("kpe2=pi", r"slots kvdc, damping not given"),
        ("kpe2=pi,damping=off", r"slot kvdc not given"),
        ("pi,kpe2=mu,kpe2=pi", r"slot 'kpe2' given twice"),
        ("kpe2=mu,pi", r"may only come first"),
        ("pi,,mu", r"empty item"),
        ("  ", r"empty --set value"),
    ],
)
def test_mistakes_are_one_line_errors(text, message):
    with pytest.raises(CosimError, match=message) as info:
        parse_set_spec(text)
    assert "\n" not in str(info.value)


def test_repeated_options():
    assert [s.label for s in parse_set_specs(["mu", "pi"])] == ["mu", "pi"]
    assert [s.label for s in parse_set_specs(None)] == ["pi"]
    assert [s.label for s in parse_set_specs("published")] == ["published"]
    with pytest.raises(CosimError, match="more than once"):
        parse_set_specs(["pi", "kpe2=pi,kvdc=pi,damping=pi"])


def test_spec_rejects_unknown_set_when_built_directly():
    with pytest.raises(CosimError, match="unknown controller set 'PI'"):
        SetSpec("PI", "pi", "pi")
