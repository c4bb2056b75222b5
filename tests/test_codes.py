"""`botlab/codes.py` is what `botlab.gen_codes` makes of the `.lcm` constants."""

from __future__ import annotations

from pathlib import Path

import pytest

import lcmtypes
from botlab import codes, gen_codes

ROOT = Path(__file__).resolve().parents[1]


def test_committed_codes_match_the_definitions() -> None:
    committed = (ROOT / "botlab" / "codes.py").read_text("utf-8")
    assert committed == gen_codes.render(), "stale botlab/codes.py: run `make generate`"


@pytest.mark.parametrize("spec", gen_codes.ENUMS, ids=lambda s: s.name)
def test_each_enum_has_the_lcm_values(spec: gen_codes.EnumSpec) -> None:
    enum = getattr(codes, spec.name)
    lcm_class = getattr(lcmtypes, spec.lcm_type)
    for member in enum:
        assert getattr(lcm_class, spec.prefix + member.name) == member.value


def test_a_constant_without_an_enum_is_an_error(tmp_path: Path) -> None:
    (tmp_path / "guidance_status_t.lcm").write_text(
        "struct guidance_status_t { int8_t state; const int8_t IDLE = 0; }\n"
        "struct other_t { int8_t x; }\n",
        "utf-8",
    )
    (tmp_path / "new_thing_t.lcm").write_text(
        "struct new_thing_t { int8_t mode; const int8_t ON = 1, OFF = 0; }", "utf-8"
    )
    with pytest.raises(ValueError, match=r"new_thing_t\.ON has no enum"):
        gen_codes.render(tmp_path)
