"""The FMU classes that work out FMPy's C prototypes once per class give every instance what FMPy
itself gives it: the same functions, argument names and types, and return types."""

from __future__ import annotations

import pytest

from cosim.fmu import open_fmu
from cosim.fmu.prototypes import fmpy_class


def _prototypes(fmu) -> dict:
    return {name: (f.argnames, tuple(f.argtypes), f.restype) for name, f in fmu._functions.items()}


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("exchange", [False, True], ids=["co_simulation", "model_exchange"])
def test_every_instance_has_fmpys_own_prototypes(stiff_fmu, version, exchange):
    from fmpy import fmi2, fmi3

    file = open_fmu(stiff_fmu[version])
    interface = "model_exchange" if exchange else "co_simulation"
    kwargs = dict(
        guid=file.model_description.guid,
        unzipDirectory=str(file.unzip_dir),
        modelIdentifier=file.identifier_for(interface),
    )
    module = fmi2 if version == 2 else fmi3
    own = getattr(module, f"FMU{version}{'Model' if exchange else 'Slave'}")(**kwargs, instanceName="fmpy")
    ours = fmpy_class(version, exchange)
    assert ours.__name__ == type(own).__name__ and issubclass(ours, type(own))
    first, second = ours(**kwargs, instanceName="first"), ours(**kwargs, instanceName="second")
    expected = _prototypes(own)
    assert len(expected) > 20
    assert _prototypes(first) == expected and _prototypes(second) == expected
    # each instance's functions are its own library handle's, as FMPy's are
    assert all(second._functions[name] is not first._functions[name] for name in expected)
    for fmu in (own, first, second):
        fmu.freeLibrary()
    file.close()


def test_only_fmi_2_and_3_are_offered():
    with pytest.raises(ValueError, match="FMI version 1: 2 or 3"):
        fmpy_class(1, False)
