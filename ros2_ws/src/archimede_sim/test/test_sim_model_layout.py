"""The Python-C seam: one description of the shared structs, checked field by field; one integrator
table whose compiled rows are the library's period entries."""

import ctypes
import dataclasses

import numpy as np
import pytest

from archimede_sim.model import layout
from archimede_sim.model import runtime as model
from archimede_sim.model.integrators import COMPILED_LOOP, INTEGRATORS, TABLE, Stepper
from archimede_sim.studies.scenarios import drop_model


def test_committed_header_is_the_description_rendered():
    assert layout.HEADER.read_text() == layout.header()


def test_binding_matches_the_compiled_structs_field_by_field():
    lib = model.load_library()
    offset, size = ctypes.c_long(), ctypes.c_long()
    for struct, binding in ((layout.AM_SIM, model._Sim), (layout.AM_MOTORS, model._Motors),
                            (layout.AM_SOLVER, model._Solver)):
        compiled = []
        while (name := lib.am_field_layout(struct.name.encode(), len(compiled), offset, size)) is not None:
            compiled.append((name.decode(), offset.value, size.value))
        assert compiled == [(f.name, getattr(binding, f.name).offset, getattr(binding, f.name).size)
                            for f in struct.fields]
        assert lib.am_struct_size(struct.name.encode()) == ctypes.sizeof(binding)


def _swapped(struct, a, b):
    fields = list(struct.fields)
    i, j = [k for k, f in enumerate(fields) if f.name in (a, b)]
    fields[i], fields[j] = fields[j], fields[i]
    return dataclasses.replace(struct, fields=tuple(fields))


def test_a_binding_with_two_doubles_swapped_is_refused():
    """kg and cg have the same type and size: only their offsets tell them apart."""
    lib = model.load_library()
    binding = layout.ctypes_struct(_swapped(layout.AM_SIM, "kg", "cg"))
    with pytest.raises(RuntimeError, match="am_sim: the compiled field 'kg' .* the binding's 'cg'"):
        layout.check(lib, layout.AM_SIM, binding)
    layout.check(lib, layout.AM_SIM, model._Sim)  # the shipped one passes


def test_a_header_edited_by_hand_is_refused_at_load(tmp_path, monkeypatch):
    """The same swap in the C struct (the header edited instead of regenerated): the library built
    with it does not load."""
    text = layout.header()
    kg, cg = "    double kg;", "    double cg;"
    lines = text.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith(kg))
    j = next(k for k, line in enumerate(lines) if line.startswith(cg))
    lines[i], lines[j] = lines[j], lines[i]
    tampered = tmp_path / "am_model.h"
    tampered.write_text("\n".join(lines) + "\n")
    monkeypatch.setattr(layout, "HEADER", tampered)
    with pytest.raises(RuntimeError, match="am_sim: the compiled field 'kg' .* the binding's 'kg'"):
        model.load_library()


def test_every_compiled_row_of_the_table_is_an_entry_of_the_library():
    """Each compiled integrator advances a free fall through its own C entry (g t^2 / 2 over 20 ms);
    the command line's choices are the table's rows."""
    m, x0 = drop_model()
    g = m.rover.ground.gravity
    assert INTEGRATORS == tuple(TABLE) and set(COMPILED_LOOP) == {n for n, i in TABLE.items() if i.entry}
    for name in COMPILED_LOOP:
        x = x0.copy()
        x[2] = 1.0  # well clear of the ground
        stepper = Stepper(m, name)
        for k in range(20):
            stepper.advance(x, k * 1e-3, (k + 1) * 1e-3)
        assert x[2] == pytest.approx(1.0 - 0.5 * g * 0.02**2, abs=1e-5), name  # implicit Euler: g h t / 2
        assert x[model.NDOF + 2] == pytest.approx(-g * 0.02, abs=1e-5), name
    with pytest.raises(ValueError, match="compiled loop needs one of"):
        m.entry("radau")
    with pytest.raises(ValueError, match="h must be 2 float64"):
        m.solver(1e-3, 1e-6, np.zeros(3), np.zeros(3, dtype=np.int64))
