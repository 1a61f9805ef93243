"""Tests of solver.fields (the one table behind the Scene's parameters, their checks, the
explorer's widgets and docs/scene.md), solver.paper (the paper's scenes and numbers) and
solver.units' display systems."""
import math
import re
from pathlib import Path

import numpy as np
import pytest

from pairflow.solver import paper, particles
from pairflow.solver.fields import (
    FIELDS,
    KINDS,
    TABLE,
    SceneError,
    check,
    markdown,
    max_reduced_area,
)
from pairflow.solver.scene import Scene
from pairflow.solver.units import RBC, UNIT_SYSTEMS, PhysicalUnits, physical_units

ROOT = Path(__file__).resolve().parents[1]


# --- the table drives the docs ----------------------------------------------------------------


def test_docs_scene_md_is_the_rendered_table():
    text = (ROOT / "docs" / "scene.md").read_text(encoding="utf-8")
    assert text == markdown(), ("docs/scene.md is stale: regenerate it with "
                                "`python -m pairflow.solver.fields > docs/scene.md`")


def test_markdown_has_one_row_per_field_with_its_limits():
    rows = {r.split("`")[1]: r for r in markdown().splitlines() if r.startswith("| `")}
    assert list(rows) == list(FIELDS)
    assert "[16, 4096], even" in rows["N"]
    assert "(0, 1]" in rows["nu"] and "(0, 1)" in rows["tol"]
    assert "[1e-16, 1)" in rows["kernel_tol"]
    assert "\\|G\\|" in rows["kernel_tol"]  # a pipe in a doc does not split the row
    assert all(row.count(" | ") == 5 for row in rows.values())


# --- the table drives the Scene's parameters --------------------------------------------------


def test_scene_parameters_are_the_table():
    declared = [n for n in Scene.param if n != "name"]
    assert declared == list(FIELDS)
    for name, f in TABLE.items():
        p = Scene.param[name]
        assert p.default == f.default and p.doc == f.param_doc(), name
        if f.type in ("real", "integer"):
            assert p.bounds == (f.low, f.high), name
            assert p.inclusive_bounds == (not f.low_open, not f.high_open), name
            assert p.allow_None == f.allow_none, name
        if f.type == "choice":
            assert p.objects == list(f.choices), name


def test_kind_choices_are_the_particle_kinds():
    assert KINDS == tuple(particles.KINDS)
    assert Scene.param.kind.objects == list(particles.KINDS)
    for kind in particles.KINDS:
        assert Scene(kind=kind, n_particles=1).kind == kind


BOUNDED = [n for n, f in TABLE.items()
           if f.type in ("real", "integer") and (f.low is not None or f.high is not None)]


def outside(f, bound, below):
    """A value beyond ``bound`` (below it if ``below``)."""
    if f.type == "integer":
        return bound - 2 if below else bound + 2  # stays even
    if below:
        return bound / 10 if bound > 0 else bound - 1.0
    return bound * 10 if bound > 0 else bound + 1.0


@pytest.mark.parametrize("name", BOUNDED)
def test_each_bound_is_enforced_as_declared(name):
    f = TABLE[name]
    for bound, is_open, below in ((f.low, f.low_open, True), (f.high, f.high_open, False)):
        if bound is None:
            continue
        value = int(bound) if f.type == "integer" else float(bound)
        if is_open:
            with pytest.raises(SceneError) as e:
                check(name, value)
            assert f"{name}={value!r}" in str(e.value) and f.interval() in str(e.value)
            inward = math.nextafter(value, math.inf if below else -math.inf)
            assert check(name, inward) == inward  # the twin: just inside is valid
        else:
            assert check(name, value) == value
        with pytest.raises(SceneError, match=re.escape(f.interval())):
            check(name, outside(f, value, below))


def test_messages_say_what_the_value_is():
    for name, bad in (("tol", 1.5), ("Ca", -2.0), ("n_particles", 40), ("kernel_tol", 0.0)):
        with pytest.raises(SceneError) as e:
            check(name, bad)
        assert TABLE[name].what and f"({TABLE[name].what})" in str(e.value), name


def test_check_normalises_values():
    for token in (math.inf, "inf", " Infinity ", None):
        assert check("W", token) is None
    with pytest.raises(SceneError, match="W=-inf"):
        check("W", -math.inf)
    assert type(check("Ca", 3)) is float
    assert check("N", np.int64(64)) == 64 and type(check("N", np.int64(64))) is int
    assert check("symmetric", np.bool_(True)) is True
    with pytest.raises(SceneError, match="symmetric=1"):
        check("symmetric", 1)  # 1 == True, but it is not a valid value
    assert check("kind", np.str_("drop")) == "drop"
    assert check("x2_offset", np.array([0.0, 1])) == [0.0, 1.0]
    (c,) = check("contours", [np.zeros((8, 2))])
    assert not c.flags.writeable


def test_the_reduced_area_limit_follows_the_kinds_inextensibility(monkeypatch):
    assert max_reduced_area("drop") == 1.0 and max_reduced_area("vesicle") == 0.99
    Scene(kind="drop", nu=0.995, n_particles=1)
    monkeypatch.setattr(particles.Drop, "inextensible", True)
    assert max_reduced_area("drop") == 0.99
    with pytest.raises(SceneError, match=r"nu=0.995 cannot be a drop.*0.99"):
        Scene(kind="drop", nu=0.995, n_particles=1)


# --- the table drives the explorer's widgets --------------------------------------------------


def test_explorer_widgets_take_their_limits_from_the_table():
    from pairflow.app.explorer.model import _WIDGET_FIELDS, DEFAULT_PRESET, ExplorerModel

    preset = paper.presets()[DEFAULT_PRESET]
    for name in _WIDGET_FIELDS:
        p, f = ExplorerModel.param[name], TABLE[name]
        assert p.default == getattr(preset, name), name
        if name != "t_end":  # the explorer pauses there: its own label
            assert p.label == f.label, name
        if f.type in ("real", "integer"):
            # no hard bounds: a value beyond the field's reaches the Scene, whose message the
            # page shows (test_explorer); the sliders' soft range and step are the field's
            assert (p.bounds, p.softbounds, p.step) == (None, f.softbounds, f.step), name
        else:
            assert p.objects == list(f.choices), name
    assert ExplorerModel.param.W.allow_None is False  # unbounded flow is its own checkbox


# --- the paper --------------------------------------------------------------------------------


def test_every_reported_number_names_its_place_in_the_paper():
    for key, r in paper.REPORTED.items():
        assert re.search(r"\b(Fig|Figs|Table|Sec)\. [0-9IV]", r.source), key
        assert r.value is None or r.bracket is None, key
        if r.bracket is not None:
            assert r.bracket[0] < r.bracket[1], key


def test_paper_reference_follows_the_reported_numbers():
    p = paper.presets()
    ref = paper.paper_reference(p["W=6"])
    assert ref.delta_x == pytest.approx(p["W=6"].dx0 - 1.4) and ref.t == 7000.0
    assert "Fig. 15" in ref.text
    assert paper.paper_reference(p["unbounded"]).delta_x == 2.4
    assert paper.paper_reference(p["W=13 short branch"]).delta_x == 3.4
    long = paper.paper_reference(p["W=13 long branch"])
    assert (long.delta_x, long.t) == (23.0, 25000.0)
    cut = paper.SHORT_BRANCH_DX0_MAX
    assert paper.paper_reference(Scene(W=13.0, dx0=cut - 0.01)).delta_x == 3.4
    assert paper.paper_reference(Scene(W=13.0, dx0=cut)).delta_x == 23.0
    # not the paper's pair: no number
    assert paper.paper_reference(p["drops Ca=0.3"]) is None
    assert paper.paper_reference(Scene(W=20.0, Ca=5.0)) is None
    assert paper.paper_reference(Scene(W=20.0, nu=0.7)) is None
    assert paper.paper_reference(Scene(W=20.0, n_particles=3)) is None
    assert paper.paper_reference(Scene(W=21.0)) is None
    assert paper.paper_reference(Scene(W=20.0)).delta_x == 2.53


def test_presets_are_built_from_the_papers_numbers():
    p = paper.presets()
    for key in ("W=6", "W=15.25", "W=13 long branch"):
        assert p[key].t_end == paper.REPORTED[key].t
    assert p["drops Ca=0.3"].Ca == paper.DROP_CA
    for name, s in p.items():
        if s.kind == paper.VESICLE_PAIR["kind"]:
            assert all(getattr(s, k) == v for k, v in paper.VESICLE_PAIR.items()), name


def test_presets_are_the_papers():
    p = paper.presets()
    assert set(p) == {"accuracy W=2", "W=20", "unbounded", "W=13 short branch",
                      "W=13 long branch", "W=3", "W=6", "W=15.25", "drops Ca=0.3"}
    for name, s in p.items():
        assert s.N == 64 and s.n_particles == 2, name
        s.validate()
    assert p["accuracy W=2"].W == 2.0 and p["accuracy W=2"].Ca == 10.0
    assert p["unbounded"].W is None
    assert (p["W=13 short branch"].W, p["W=13 short branch"].dx0) == (13.0, 2.2)
    assert (p["W=13 long branch"].W, p["W=13 long branch"].dx0) == (13.0, 10.0)
    assert (p["W=3"].W, p["W=3"].dx0) == (3.0, 3.9)
    assert p["W=6"].W == 6.0
    assert (p["W=15.25"].W, p["W=15.25"].dx0) == (15.25, 10.0)
    d = p["drops Ca=0.3"]
    assert (d.kind, d.Ca, d.W) == ("drop", 0.3, 6.0)
    assert all(s.kind == "vesicle" and s.Ca == 10.0 and s.nu == 0.65
               for n, s in p.items() if n != "drops Ca=0.3")


def test_scene_presets_delegates_with_fresh_scenes():
    a, b = Scene.presets(), paper.presets()
    assert list(a) == list(b)
    assert all(a[k].to_dict() == b[k].to_dict() and a[k] is not b[k] for k in a)


def test_accuracy_table_errors_fall_with_N():
    rows = [paper.ACCURACY_TABLE[N] for N in sorted(paper.ACCURACY_TABLE)]
    assert sorted(paper.ACCURACY_TABLE) == [120, 180, 240]
    for a, b in zip(rows, rows[1:], strict=False):  # consecutive pairs
        assert all(x > y for x, y in zip(a, b, strict=True))


# --- units ------------------------------------------------------------------------------------


def test_display_units():
    from pairflow.app.explorer.model import ExplorerModel

    assert ExplorerModel.param.units.objects == list(UNIT_SYSTEMS) and len(UNIT_SYSTEMS) == 2
    assert RBC == physical_units()
    assert RBC.micrometres(1.0) == pytest.approx(3.0)


def test_physical_units():
    u = physical_units()
    assert isinstance(u, PhysicalUnits)
    assert (u.R_m, u.tau_c_s) == (3e-6, 0.25)
    assert u.length_um == pytest.approx(3.0)
    assert u.velocity_um_per_s == pytest.approx(12.0)
    assert u.seconds(100.0) == pytest.approx(25.0)
    assert u.micrometres(2.53) == pytest.approx(7.59)
    assert u.shear_rate_per_s(10.0) == pytest.approx(40.0)
    assert physical_units(tau_c_s=0.1).shear_rate_per_s(10.0) == pytest.approx(100.0)
    with pytest.raises(ValueError, match="tau_c_s=0"):
        physical_units(tau_c_s=0)
