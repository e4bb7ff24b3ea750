"""Units as FMI defines them (cosim.units): conversions by SI base-unit exponents, factor and offset,
from an FMU's own UnitDefinitions and display units, in port maps and on wires."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from cosim import Diagram, FmuBlock, Master
from cosim.errors import DiagramError, InputError
from cosim.library import Constant, Gain
from cosim.units import conversion, parse

from .test_fmu_block import _edited, free_response


@pytest.mark.parametrize(
    ("unit_from", "unit_to", "scale", "offset"),
    [
        ("m", "cm", 100.0, 0.0),
        ("cm", "m", 0.01, 0.0),
        ("degC", "K", 1.0, 273.15),
        ("N.m", "mN.m", 1000.0, 0.0),
        ("rpm", "rad/s", 2 * math.pi / 60, 0.0),
        ("deg/s", "rad/s", math.pi / 180, 0.0),
        ("m/s2", "N/kg", 1.0, 0.0),
        ("kg.m2", "J.s2", 1.0, 0.0),
        ("ft", "in", 12.0, 0.0),
        ("N.m", "J", 1.0, 0.0),
        ("1/s", "Hz", 1.0, 0.0),
    ],
)
def test_units_convert_by_their_si_definitions(unit_from, unit_to, scale, offset):
    got = conversion(unit_from, unit_to)
    assert got is not None and got[0] == pytest.approx(scale, rel=1e-12) and got[1] == pytest.approx(offset, abs=1e-12)


def test_temperatures_convert_with_their_offsets():
    scale, offset = conversion("degF", "degC")
    assert scale * 212.0 + offset == pytest.approx(100.0, abs=1e-12)
    assert scale * 32.0 + offset == pytest.approx(0.0, abs=1e-12)
    scale, offset = conversion("K", "degF")
    assert scale * 0.0 + offset == pytest.approx(-459.67, abs=1e-9)


@pytest.mark.parametrize(("unit_from", "unit_to"), [("m", "s"), ("N", "N.m"), ("furlong", "m"), ("degC.m", "K.m")])
def test_units_that_do_not_convert_say_so(unit_from, unit_to):
    assert conversion(unit_from, unit_to) is None


def test_parse_reads_products_quotients_powers_and_prefixes():
    assert parse("kg.m2/s2") == parse("J") and parse("m.s-2") == parse("m/s2") and parse("1") == parse("rad/rad")
    assert parse("mm").factor == pytest.approx(1e-3) and parse("km/h").factor == pytest.approx(1 / 3.6)


def _with_units(xml: str) -> str:
    """The msd's x declared in degF (a BaseUnit with factor and offset) and m given a display unit
    'milli' (factor 1000) that only this FMU defines."""
    definitions = (
        '<UnitDefinitions><Unit name="degF"><BaseUnit K="1" factor="0.5555555555555556" offset="255.37222222222223"/>'
        '</Unit><Unit name="m"><BaseUnit m="1"/><DisplayUnit name="milli" factor="1000"/></Unit>'
    )
    xml = re.sub(r"<UnitDefinitions>", definitions, xml, count=1)
    xml = re.sub(r'(<Float64 name="x"[^>]*?)unit="m"', r'\1unit="degF"', xml, count=1)
    return xml


def _pushed(fmu, ports, output):
    d = Diagram()
    d.add(FmuBlock("plant", fmu, parameters={"m": 2.0, "k": 8.0, "c": 0.8}, ports=ports))
    d.add(Constant("f", value=1.5, unit="N"))
    d.connect("f.y", "plant.F")
    master = Master(d, 1e-3)
    rows = []

    class Rows:
        decimation = 1

        def sample(self, k, t):
            rows.append((t, float(master.built.outputs["plant"][output][0])))

    master.run(2.0, recorder=Rows())
    for block in master.built.blocks:
        block.close()
    return np.array(rows)


def test_a_port_map_converts_by_the_fmus_own_unit_definitions(msd_fmu, tmp_path):
    """x (declared degF by the FMU) mapped to degC: (x - 32) 5/9 of the closed-form response."""
    fmu = _edited(msd_fmu[3], tmp_path / "units.fmu", _with_units)
    rows = _pushed(fmu, {"x_c": {"variable": "x", "unit": "degC"}}, "x_c")
    x, _ = free_response(rows[:, 0], 2.0, 8.0, 0.8, 0.0, 0.0, 1.5)
    assert np.max(np.abs(rows[:, 1] - (x - 32.0) * 5.0 / 9.0)) < 1e-9


def _display_unit(xml: str) -> str:
    """m given a display unit 'milli' (factor 1000) that only this FMU defines."""
    return re.sub(
        r"<UnitDefinitions>",
        '<UnitDefinitions><Unit name="m"><BaseUnit m="1"/><DisplayUnit name="milli" factor="1000"/></Unit>',
        xml.replace('<Unit name="m" />', ""),
        count=1,
    )


def test_a_display_unit_only_the_fmu_defines_converts_too(msd_fmu, tmp_path):
    fmu = _edited(msd_fmu[3], tmp_path / "display.fmu", _display_unit)
    rows = _pushed(fmu, {"x_milli": {"variable": "x", "unit": "milli"}}, "x_milli")
    x, _ = free_response(rows[:, 0], 2.0, 8.0, 0.8, 0.0, 0.0, 1.5)
    assert np.max(np.abs(rows[:, 1] - 1000.0 * x)) < 1e-9
    with pytest.raises(InputError, match="'m', which does not convert to 'milli'"):
        FmuBlock("plant", msd_fmu[3], ports={"x_milli": {"variable": "x", "unit": "milli"}})  # not defined there


def test_a_wire_between_convertible_units_converts_and_check_says_so(msd_fmu, tmp_path):
    """msd.x in m into a gain that takes cm: the diagram puts a conversion on the wire, firing with
    the plant, so the gain sees 100 x; cosim check notes it; m into s stays an error."""
    from cosim.check import check_study

    d = Diagram()
    d.add(FmuBlock("plant", msd_fmu[3], period=2))
    d.add(Constant("f", value=1.5, unit="N"))
    d.add(Gain("g", k=1.0, unit_in="cm", unit_out="cm"))
    d.connect("f.y", "plant.F")
    d.connect("plant.x", "g.u")
    master = Master(d, 1e-3)
    converter = master.built.blocks[[b.name for b in master.built.blocks].index("g_u_units")]
    assert (converter.period, converter.offset) == (2, 0) and master.built.conversions[0][2:] == ("m", "cm", 100.0, 0.0)
    master.run(1.0)
    out = master.built.outputs
    assert out["g"].y[0] == 100.0 * out["plant"].x[0] and out["plant"].x[0] > 0.01
    for block in master.built.blocks:
        block.close()
    study = tmp_path / "s.toml"
    study.write_text(
        '[study]\nduration = 0.1\nstep = 0.001\n[plant]\nfmu = "msd"\n'
        '[blocks.f]\ntype = "Constant"\nparameters = { value = 1.5, unit = "N" }\n'
        '[blocks.g]\ntype = "Gain"\nparameters = { unit_in = "cm", unit_out = "cm" }\n'
        '[wires]\n"plant.F" = "f.y"\n"g.u" = "plant.x"\n'
    )
    report = check_study(study)
    assert report.ok and any("note: wire plant.x -> g.u converts 'm' to 'cm' (x 100)" in line for line in report.lines)
    bad = Diagram()
    bad.add(FmuBlock("plant", msd_fmu[3]))
    bad.add(Constant("f", value=1.5, unit="N"))
    bad.add(Gain("g", k=1.0, unit_in="s", unit_out="s"))
    bad.connect("f.y", "plant.F")
    bad.connect("plant.x", "g.u")
    with pytest.raises(DiagramError, match="unit 'm' does not match 's', nor converts to it"):
        bad.build()


def test_an_input_port_map_converts_with_its_offset(faulty_fmu, tmp_path):
    """The faulty FMU's u declared in degF, fed in degC through a port map: 100 degC arrives as 212,
    which its direct output (gain u, at the same instant) shows."""

    def in_fahrenheit(xml: str) -> str:
        definitions = (
            '<UnitDefinitions><Unit name="degF">'
            '<BaseUnit K="1" factor="0.5555555555555556" offset="255.37222222222223"/></Unit>'
        )
        xml = xml.replace("<UnitDefinitions>", definitions, 1)
        return re.sub(r'(<Float64 name="u"[^>]*?)unit="1"', r'\1unit="degF"', xml, count=1)

    fmu = _edited(faulty_fmu[3], tmp_path / "fahrenheit.fmu", in_fahrenheit)
    d = Diagram()
    d.add(FmuBlock("plant", fmu, ports={"u_c": {"variable": "u", "unit": "degC"}}))
    d.add(Constant("hot", value=100.0, unit="degC"))
    d.connect("hot.y", "plant.u_c")
    master = Master(d, 1e-3)
    master.run(0.01)
    assert master.built.outputs["plant"].direct[0] == pytest.approx(212.0, abs=1e-9)
    for block in master.built.blocks:
        block.close()
