"""settings_dataclass behaves as @dataclass(frozen=True) does: the stdlib's generated methods are the reference."""

from __future__ import annotations

import dataclasses

import pytest

from tiltcan.config import Settings, load_settings
from tiltcan.schema import setting, settings_dataclass


class _Table:
    gain: float = setting(0.5, doc="a gain")
    name: str = setting("x", doc="a name")
    items: tuple[int, ...] = setting((1, 2), doc="some items")
    hidden: int = dataclasses.field(default=3, repr=False, compare=False)


Shared = settings_dataclass(type("Shared", (_Table,), {"__annotations__": dict(_Table.__annotations__)}))
Reference = dataclasses.dataclass(frozen=True)(type("Reference", (_Table,), {"__annotations__": dict(_Table.__annotations__)}))


@pytest.mark.parametrize("kwargs", [{}, {"gain": 2.0}, {"name": "y", "items": (3,)}, {"hidden": 9}])
def test_repr_eq_hash_as_the_generated_ones(kwargs) -> None:
    a, ref = Shared(**kwargs), Reference(**kwargs)
    assert repr(a) == repr(ref).replace("Reference(", "Shared(")
    assert (a == Shared()) == (ref == Reference())
    assert (hash(a) == hash(Shared())) == (hash(ref) == hash(Reference()))
    assert hash(a) == hash(ref)  # both hash the tuple of the compared fields
    assert a != ref  # another class: never equal
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.gain = 1.0  # type: ignore[misc]


def test_the_settings_tree_compares_by_value() -> None:
    a, b = load_settings(), Settings()
    assert a == b and hash(a) == hash(b)
    c = dataclasses.replace(b, estimation=dataclasses.replace(b.estimation, gap_s=b.estimation.gap_s * 2))
    assert c != b
    assert repr(b).startswith("Settings(bus=BusSettings(interface=")
