"""Tests of solver.scene: the validated, JSON-serialisable description of a run.

Geometric reference values come from closed forms (the ellipse of reduced area ν via E(m), the
polygon shoelace formula), not from the module under test.
"""
import json
import math
import re
from pathlib import Path

import numpy as np
import param
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import quad
from scipy.optimize import brentq
from scipy.special import ellipe

from pairflow.solver.curve import Curve
from pairflow.solver.scene import KINDS, SCHEMES, Scene, SceneError

NU = 0.65


def ellipse_axes(nu):
    """Semi-axes (a, b), a·b = 1 (area π), of the ellipse of reduced area nu (closed form)."""
    if nu == 1.0:
        return 1.0, 1.0
    q = brentq(lambda q: math.pi**2 * q / (4 * ellipe(1 - q * q) ** 2) - nu, 1e-6, 1.0,
               xtol=1e-15)
    a = 1.0 / math.sqrt(q)
    return a, q * a


A, B = ellipse_axes(NU)
DS64 = 2 * math.pi / math.sqrt(NU) / 64  # mean node spacing: perimeter 2π/√ν over N = 64


def shoelace(nodes):
    x, y = nodes[:, 0], nodes[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def number_after(pattern, text):
    m = re.search(pattern + r"\s*(-?[0-9.]+(?:e-?[0-9]+)?)", text)
    assert m, f"no number after {pattern!r} in: {text}"
    return float(m.group(1))


def star_contour(M=100, amp=0.2, lobes=5):
    """r = 1 + amp·cos(lobes·φ), scaled to area π: mirror-symmetric in x2, centroid at 0."""
    p = 2 * math.pi * np.arange(M) / M
    r = (1 + amp * np.cos(lobes * p)) / math.sqrt(1 + amp**2 / 2)
    return np.column_stack((r * np.cos(p), r * np.sin(p)))


def egg_contour(M=96):
    """r = 1 + 0.2 sin φ (not symmetric under x2 → −x2), centred and scaled to area π."""
    c = Curve.from_function(lambda p: ((1 + 0.2 * np.sin(p)) * np.cos(p),
                                       (1 + 0.2 * np.sin(p)) * np.sin(p)), M)
    nodes = (c.nodes - c.centroid) * math.sqrt(math.pi / c.area)
    return nodes


# --- defaults and construction ----------------------------------------------------------------


def test_defaults_are_the_briefs():
    s = Scene()
    assert (s.kind, s.nu, s.n_particles, s.dx0, s.shape, s.N, s.scheme) == (
        "vesicle", 0.65, 2, 4.0, "ellipse", 64, "implicit")
    assert (s.dt, s.dt_min, s.dt_max, s.tol, s.t_end, s.output_dt, s.kernel_tol) == (
        None, 1e-6, 0.5, 1e-4, 100.0, 0.5, 1e-12)
    assert s.x2_offset == [] and s.contours == [] and s.symmetric == "auto"


def test_every_parameter_documents_unit_and_default():
    for name, p in Scene.param.objects("existing").items():
        if name == "name":
            continue
        assert p.doc and "Default" in p.doc, name
        assert re.search(r"\bR\b|τc|dimensionless|kind|shape|scheme|symmetry", p.doc), name


# --- JSON -------------------------------------------------------------------------------------


def assert_round_trip(s):
    text = s.to_json()
    back = Scene.from_json(text)
    assert back.to_dict() == s.to_dict()
    assert back.to_json() == text
    for k in s.to_dict():
        if k == "version":
            continue
        got = getattr(back, k)
        if k == "contours":
            assert len(got) == len(s.contours)
            for g, c in zip(got, s.contours, strict=True):
                np.testing.assert_array_equal(g, c)
        else:
            assert got == getattr(s, k), k
    # strict JSON: no NaN/Infinity tokens
    json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}"))


@pytest.mark.parametrize("name", sorted(Scene.presets()))
def test_presets_round_trip(name):
    assert_round_trip(Scene.presets()[name])


@st.composite
def scenes(draw):
    kind = draw(st.sampled_from(KINDS))
    # a vesicle cannot be (nearly) a circle: its tension would be undetermined
    shape = "ellipse" if kind == "vesicle" else draw(st.sampled_from(["ellipse", "circle"]))
    nu = draw(st.floats(0.5, 0.99 if kind == "vesicle" else 1.0))
    a, b = ellipse_axes(nu) if shape == "ellipse" else (1.0, 1.0)
    n = draw(st.integers(1, 4))
    W = draw(st.one_of(st.none(), st.floats(0.0, 30.0).map(lambda g: 2 * b + 2.0 + g)))
    room = max(0.0, 0.5 * (W - 2 * b - 2.0)) if W is not None else 3.0
    symmetric = draw(st.sampled_from([True, False, "auto"]))
    if symmetric is True:
        offsets = draw(st.sampled_from([[], [0.0] * n]))
    else:
        offsets = draw(st.one_of(st.just([]), st.lists(st.floats(-room, room), min_size=n,
                                                       max_size=n)))
    dt = draw(st.one_of(st.none(), st.floats(1e-7, 1.0)))
    dt_min = draw(st.floats(1e-9, 1e-3))
    return Scene(
        kind=kind, W=W, Ca=draw(st.floats(1e-3, 1e3)), nu=nu,
        n_particles=n, dx0=2 * a + 1.0 + draw(st.floats(0.0, 8.0)), x2_offset=offsets,
        shape=shape, N=draw(st.sampled_from([64, 96, 128])), scheme=draw(st.sampled_from(SCHEMES)),
        dt=dt, dt_min=dt_min, dt_max=dt_min + draw(st.floats(0.0, 5.0)),
        tol=draw(st.floats(1e-12, 0.5)), t_end=draw(st.floats(1e-3, 1e5)),
        output_dt=draw(st.floats(1e-3, 100.0)), kernel_tol=draw(st.floats(1e-16, 1e-2)),
        symmetric=symmetric,
    )


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenes())
def test_random_scenes_round_trip(s):
    assert_round_trip(s)


def test_contour_scene_round_trips_exactly():
    star = star_contour(M=100)
    s = Scene(shape="contour", contours=[star], W=8.0, dx0=3.0)
    assert_round_trip(s)
    d = json.loads(s.to_json())
    assert isinstance(d["contours"][0], list) and len(d["contours"][0]) == 100
    assert d["contours"][0][7] == [float(star[7, 0]), float(star[7, 1])]


def test_W_none_is_inf_in_json():
    s = Scene(W=None)
    assert s.to_dict()["W"] == "inf"
    assert '"W": "inf"' in s.to_json()
    base = s.to_dict()
    for token in ('"inf"', "null", "Infinity", '"Infinity"'):
        text = s.to_json().replace('"W": "inf"', f'"W": {token}')
        assert Scene.from_json(text).W is None, token
    assert Scene(W=float("inf")).W is None
    assert Scene.from_dict({**base, "W": 7.5}).W == 7.5


def test_version_is_written_and_checked():
    d = Scene().to_dict()
    assert d["version"] == 1
    with pytest.raises(SceneError, match=r"version=2"):
        Scene.from_dict({**d, "version": 2})
    d.pop("version")
    assert Scene.from_dict(d).to_dict() == Scene().to_dict()


@pytest.mark.parametrize("key", ["Wdth", "dx_0", "ca", "name", "x2_offsets"])
def test_unknown_json_key_is_refused(key):
    d = {**Scene().to_dict(), key: 3}
    with pytest.raises(SceneError, match=re.escape(repr(key))):
        Scene.from_dict(d)
    with pytest.raises(SceneError, match=re.escape(repr(key))):
        Scene.from_json(json.dumps(d))


def test_unknown_key_suggests_the_close_one():
    with pytest.raises(SceneError, match=r"did you mean 'dx0'"):
        Scene.from_dict({"dx_0": 3.0})


def test_bad_json_text_and_types():
    with pytest.raises(SceneError, match="does not parse"):
        Scene.from_json("{not json")
    with pytest.raises(SceneError, match="JSON object"):
        Scene.from_json("[1, 2]")
    with pytest.raises(SceneError, match=r"N='64'"):
        Scene.from_json('{"N": "64"}')
    with pytest.raises(SceneError, match=r"Ca=-1.0"):
        Scene.from_json('{"Ca": -1}')


# --- validation -------------------------------------------------------------------------------

# (parameter, bad value, pieces that the message must contain)
SINGLE_VALUE_ERRORS = [
    ("kind", "bubble", ["kind='bubble'", "'vesicle'", "'drop'"]),
    ("shape", "square", ["shape='square'", "'ellipse'", "'circle'", "'contour'"]),
    ("scheme", "rk4", ["scheme='rk4'", "'implicit'", "'paper'"]),
    ("Ca", 0.0, ["Ca=0.0", "> 0"]),
    ("Ca", -2.0, ["Ca=-2.0", "> 0"]),
    ("Ca", math.nan, ["Ca=nan", "finite"]),
    ("Ca", math.inf, ["Ca=inf", "finite"]),
    ("W", 0.0, ["W=0.0", "(0, 10000]"]),
    ("W", -3.0, ["W=-3.0", "(0, 10000]"]),
    ("W", 1e308, ["W=1e+308", "(0, 10000]"]),  # overflowed the plots, then the solve
    ("W", math.nan, ["W=nan"]),
    ("nu", 0.0, ["nu=0.0", "(0, 1]"]),
    ("nu", 1.2, ["nu=1.2", "(0, 1]"]),
    ("nu", math.nan, ["nu=nan"]),
    ("N", 15, ["N=15", "16"]),
    ("N", 8, ["N=8", "16"]),
    ("N", 63, ["N=63", "even"]),
    ("N", 64.0, ["N=64.0", "integer"]),
    ("N", True, ["N=True", "integer"]),
    ("dt", 0.0, ["dt=0.0", "> 0"]),
    ("dt", -1e-3, ["dt=-0.001", "> 0"]),
    ("dt", math.nan, ["dt=nan"]),
    ("dt_min", 0.0, ["dt_min=0.0", "> 0"]),
    ("dt_max", -1.0, ["dt_max=-1.0", "> 0"]),
    ("tol", 0.0, ["tol=0.0", "(0, 1)"]),
    ("tol", 1.0, ["tol=1.0", "(0, 1)"]),
    ("tol", 1.5, ["tol=1.5", "(0, 1)"]),
    ("tol", math.nan, ["tol=nan"]),
    ("t_end", 0.0, ["t_end=0.0", "> 0"]),
    ("t_end", -5.0, ["t_end=-5.0", "> 0"]),
    ("t_end", math.inf, ["t_end=inf"]),
    ("output_dt", 0.0, ["output_dt=0.0", "> 0"]),
    ("output_dt", math.nan, ["output_dt=nan"]),
    ("n_particles", 0, ["n_particles=0", "[1, 32]"]),
    ("n_particles", 33, ["n_particles=33", "[1, 32]"]),
    ("kernel_tol", 0.0, ["kernel_tol=0.0", "1e-16"]),
    ("kernel_tol", math.nan, ["kernel_tol=nan"]),
    ("tau_tens", 0.0, ["tau_tens=0.0", "(0, 1]"]),
    ("tau_tens", 2.0, ["tau_tens=2.0", "(0, 1]"]),
    ("dx0", 0.0, ["dx0=0.0", "> 0"]),
    ("dx0", math.nan, ["dx0=nan"]),
    ("x2_offset", [math.nan, 0.0], ["x2_offset[0]=nan"]),
    ("x2_offset", [0.0, math.inf], ["x2_offset[1]=inf"]),
    ("contours", [np.full((16, 2), math.nan)], ["contours[0]", "not finite"]),
    ("contours", [np.zeros((16, 3))], ["contours[0]", "(16, 3)", "(M, 2)"]),
    ("symmetric", "yes", ["symmetric='yes'"]),
]


@pytest.mark.parametrize("name, value, pieces", SINGLE_VALUE_ERRORS,
                         ids=[f"{n}={v!r}" for n, v, _ in SINGLE_VALUE_ERRORS])
def test_single_value_errors_name_value_and_limit(name, value, pieces):
    with pytest.raises(SceneError) as e:
        Scene(**{name: value})
    for piece in pieces:
        assert piece in str(e.value), (piece, str(e.value))
    # the same value set on a valid scene is refused and not stored
    s = Scene()
    before = s.to_dict()
    with pytest.raises(SceneError):
        setattr(s, name, value)
    assert s.to_dict() == before


def test_scene_error_is_a_value_error():
    assert issubclass(SceneError, ValueError)


def test_dt_min_above_dt_max():
    with pytest.raises(SceneError) as e:
        Scene(dt_min=1.0, dt_max=0.5)
    assert "dt_min=1.0" in str(e.value) and "dt_max=0.5" in str(e.value)
    Scene(dt_min=0.5, dt_max=0.5)  # equal is allowed


def test_W_too_narrow_names_the_width_needed():
    need = 2 * B + 4 * DS64  # height plus 2 ds on each side
    with pytest.raises(SceneError) as e:
        Scene(W=1.5)
    msg = str(e.value)
    assert "W=1.5" in msg
    assert number_after(r"W >=", msg) == pytest.approx(need, rel=1e-5)
    Scene(W=need * (1 + 1e-9))
    with pytest.raises(SceneError, match="too narrow"):
        Scene(W=need * (1 - 1e-7))


def test_height_is_measured_between_the_nodes():
    # N = 66: no node sits at the top of the ellipse (66/4 is not whole); its true height counts
    need = 2 * B + 4 * (2 * math.pi / math.sqrt(NU) / 66)
    Scene(W=need * (1 + 1e-9), N=66)
    with pytest.raises(SceneError, match="too narrow"):
        Scene(W=need * (1 - 1e-7), N=66)


def test_W_too_narrow_for_circle_and_drops():
    need = 2.0 + 4 * (2 * math.pi / 64)
    with pytest.raises(SceneError) as e:
        Scene(kind="drop", shape="circle", W=2.3)
    assert number_after(r"W >=", str(e.value)) == pytest.approx(need, rel=1e-5)


@pytest.mark.parametrize("offset, wall", [(0.3, "+1"), (-0.25, "−1")])
def test_particle_touching_a_wall(offset, wall):
    limit = 1.0 - B - 2 * DS64
    with pytest.raises(SceneError) as e:
        Scene(W=2.0, x2_offset=[0.0, offset])
    msg = str(e.value)
    assert f"x2_offset={offset!r}" in msg and "particle 1" in msg and f"x2 = {wall}" in msg
    lo, hi = map(float, re.search(r"\[(-?[0-9.e-]+), (-?[0-9.e-]+)\]", msg).groups())
    assert (lo, hi) == (pytest.approx(-limit, rel=1e-5), pytest.approx(limit, rel=1e-5))
    Scene(W=2.0, x2_offset=[0.0, math.copysign(limit * (1 - 1e-7), offset)])


def test_overlapping_particles_refused():
    with pytest.raises(SceneError) as e:
        Scene(dx0=3.0)
    assert "overlap" in str(e.value) and "dx0=3.0" in str(e.value)
    with pytest.raises(SceneError, match="overlap"):
        Scene(dx0=0.5, x2_offset=[0.0, 0.3], W=None)


def test_gap_below_two_ds_refused_and_the_hint_is_sufficient():
    need = 2 * A + 2 * DS64  # ellipses on one line: the closest points are their tips
    with pytest.raises(SceneError) as e:
        Scene(dx0=3.6)
    msg = str(e.value)
    assert "dx0=3.6" in msg and "apart" in msg
    assert number_after(r"2 ds =", msg) == pytest.approx(2 * DS64, rel=1e-5)
    assert number_after(r"are", msg) == pytest.approx(3.6 - 2 * A, rel=1e-3)
    hint = number_after(r"dx0 >=", msg)
    assert hint == pytest.approx(need, rel=1e-6)
    Scene(dx0=hint * (1 + 1e-6))
    with pytest.raises(SceneError):
        Scene(dx0=need * (1 - 1e-6))


def test_three_particles_every_pair_checked():
    # non-neighbours: particle 0 and 2 collide through large offsets while 0-1, 1-2 are fine
    with pytest.raises(SceneError, match="particles 0 and 2"):
        Scene(kind="drop", n_particles=3, dx0=1.05, shape="circle", W=None,
              x2_offset=[0.0, 2.7, 0.0])
    Scene(kind="drop", n_particles=3, dx0=1.05, shape="circle", W=None, x2_offset=[0.0, 2.7, 5.4])


def test_x2_offset_length_must_match():
    with pytest.raises(SceneError, match=r"2 entries for n_particles=3"):
        Scene(n_particles=3, x2_offset=[0.0, 0.0])


# --- contours ---------------------------------------------------------------------------------


def test_contour_area_must_be_pi():
    big = star_contour() * math.sqrt(1.01)
    with pytest.raises(SceneError) as e:
        Scene(shape="contour", contours=[big])
    msg = str(e.value)
    assert "contours[0]" in msg and "area" in msg and "1e-06" in msg
    assert number_after(r"encloses area", msg) == pytest.approx(1.01 * math.pi, rel=1e-9)
    Scene(shape="contour", contours=[star_contour() * math.sqrt(1 + 5e-7)])


def test_contour_must_be_counter_clockwise_and_centred():
    with pytest.raises(SceneError, match=r"contours\[0\].*counter-clockwise"):
        Scene(shape="contour", contours=[star_contour()[::-1]])
    with pytest.raises(SceneError, match=r"contours\[0\].*centroid"):
        Scene(shape="contour", contours=[star_contour() + [0.01, 0.0]])


def test_contour_count_must_match():
    with pytest.raises(SceneError, match=r"n_particles=2, got 3 contours"):
        Scene(shape="contour", contours=[star_contour()] * 3)
    with pytest.raises(SceneError, match=r"got 0 contours"):
        Scene(shape="contour")
    with pytest.raises(SceneError, match=r"M >= 8"):
        Scene(shape="contour", contours=[star_contour(M=6)])


def test_contour_scene_initial_curves():
    star, egg = star_contour(M=100), egg_contour(M=96)
    s = Scene(shape="contour", contours=[star, egg], W=10.0, dx0=3.5, x2_offset=[0.5, -0.5])
    curves = s.initial_curves()
    assert [c.N for c in curves] == [64, 64]
    for c in curves:
        assert c.area == pytest.approx(math.pi, rel=1e-10)
    np.testing.assert_allclose(curves[0].centroid, [1.75, 0.5], atol=1e-12)
    np.testing.assert_allclose(curves[1].centroid, [-1.75, -0.5], atol=1e-12)
    # the star's shape is kept: node radii from the centre match r(φ)
    rel = curves[0].nodes - curves[0].centroid
    p = np.arctan2(rel[:, 1], rel[:, 0])
    r = (1 + 0.2 * np.cos(5 * p)) / math.sqrt(1.02)
    np.testing.assert_allclose(np.hypot(rel[:, 0], rel[:, 1]), r, atol=1e-12)


def test_symmetric_needs_centred_mirror_symmetric_particles():
    Scene(symmetric=True)
    Scene(symmetric=True, shape="contour", contours=[star_contour()], dx0=3.0)
    with pytest.raises(SceneError, match=r"x2_offset\[1\]=0.5"):
        Scene(symmetric=True, x2_offset=[0.0, 0.5])
    with pytest.raises(SceneError, match="mirror-symmetric"):
        Scene(symmetric=True, shape="contour", contours=[egg_contour()], dx0=3.0)


def test_a_vesicle_cannot_start_as_a_circle():
    with pytest.raises(SceneError, match=r"nu=1.0 cannot be a vesicle.*0.99"):
        Scene(kind="vesicle", nu=1.0)
    with pytest.raises(SceneError, match="shape='circle' cannot be a vesicle"):
        Scene(kind="vesicle", shape="circle")
    assert Scene(kind="drop", shape="circle").kind == "drop"
    assert Scene(kind="vesicle", nu=0.99).nu == 0.99


def test_auto_symmetry_is_enforced_exactly_when_the_initial_scene_has_it():
    assert Scene().mirror_symmetric()
    assert Scene(symmetric="auto", shape="contour", contours=[star_contour()],
                 dx0=3.0).mirror_symmetric()
    assert not Scene(x2_offset=[0.0, 0.3]).mirror_symmetric()
    assert not Scene(shape="contour", contours=[egg_contour()], dx0=3.0).mirror_symmetric()
    assert not Scene(symmetric=False).mirror_symmetric()
    assert Scene.from_json(Scene(symmetric="auto").to_json()).symmetric == "auto"


# --- initial curves ---------------------------------------------------------------------------


def check_curves(s):
    curves = s.initial_curves()
    n = s.n_particles
    assert len(curves) == n
    offsets = s.x2_offset or [0.0] * n
    for i, c in enumerate(curves):
        assert isinstance(c, Curve) and c.N == s.N
        assert shoelace(c.nodes) > 0  # counter-clockwise
        assert c.area == pytest.approx(math.pi, rel=1e-10)
        if s.shape == "ellipse":
            # the N-node perimeter of a slender ellipse converges like e^(-cN): at N = 64 and
            # ν = 0.5 it is 8e-10 off
            tol = 1e-10 if s.N >= 96 or s.nu >= 0.6 else 1e-8
            assert c.reduced_area == pytest.approx(s.nu, rel=tol)
            a, b = ellipse_axes(s.nu)
            ext = c.nodes.max(axis=0) - c.nodes.min(axis=0)
            assert ext[0] == pytest.approx(2 * a, rel=1e-9)  # major axis along the flow
        elif s.shape == "circle":
            assert c.reduced_area == pytest.approx(1.0, rel=1e-12)
        assert c.centroid[1] == pytest.approx(offsets[i], abs=1e-12)
    x1 = np.array([c.centroid[0] for c in curves])
    assert np.all(np.diff(x1) < 0)  # the leading particle (largest x1) first
    np.testing.assert_allclose(-np.diff(x1), s.dx0, rtol=1e-12)
    assert abs(x1.mean()) <= 1e-12 * max(1.0, s.dx0 * n)


@pytest.mark.parametrize("name", sorted(Scene.presets()))
def test_presets_initial_curves(name):
    check_curves(Scene.presets()[name])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenes())
def test_random_scenes_initial_curves(s):
    check_curves(s)


def test_reduced_area_one_ulp_below_one():
    # solver.curve's root bracket is empty there (hypothesis found it); the scene still builds
    nu = 1.0 - 2.0**-53
    c = Scene(kind="drop", nu=nu, n_particles=1).initial_curves()[0]
    assert c.reduced_area == pytest.approx(nu, rel=1e-12)
    assert c.area == pytest.approx(math.pi, rel=1e-12)


def test_paper_ellipse_axes():
    c = Scene(n_particles=1).initial_curves()[0]
    ext = c.nodes.max(axis=0) - c.nodes.min(axis=0)
    np.testing.assert_allclose(ext / 2, [1.75725, 0.56907], atol=5e-6)  # docs/physics.md
    assert c.perimeter == pytest.approx(7.79333, abs=5e-6)


def test_equal_arclength_option():
    c = Scene().initial_curves(equal_arclength=True)[0]
    rel = c.nodes - [2.0, 0.0]
    np.testing.assert_allclose((rel[:, 0] / A) ** 2 + (rel[:, 1] / B) ** 2, 1.0, atol=1e-12)
    # the exact ellipse's arclength between consecutive nodes is perimeter/N
    t = np.unwrap(np.arctan2(rel[:, 1] / B, rel[:, 0] / A))
    t = np.append(t, t[0] + 2 * math.pi)

    def speed(u):
        return np.hypot(A * np.sin(u), B * np.cos(u))

    arcs = [quad(speed, t[k], t[k + 1], epsabs=1e-14)[0] for k in range(64)]
    # to the resolution of the speed's Fourier series at N = 64 (its branch points are at
    # Im θ = atanh(b/a) ≈ 0.34, so ~e^(-0.34·32)); the default sampling varies by a factor a/b
    np.testing.assert_allclose(arcs, 2 * math.pi / math.sqrt(NU) / 64, rtol=1e-5)
    plain = Scene().initial_curves()[0].speed
    assert plain.max() / plain.min() == pytest.approx(A / B, rel=1e-12)
    assert c.area == pytest.approx(math.pi, rel=1e-6)


def test_initial_curves_revalidates_lists_edited_in_place():
    s = Scene(W=2.0, x2_offset=[0.0, 0.0])
    s.x2_offset[1] = 0.5  # in place: no watcher sees it
    with pytest.raises(SceneError, match=r"x2_offset=0.5"):
        s.initial_curves()
    t = Scene(x2_offset=[0.0, 0.0])
    t.x2_offset[0] = math.nan  # a NaN compares False with every limit: only validate() sees it
    with pytest.raises(SceneError, match=r"x2_offset\[0\]=nan"):
        t.initial_curves()


# --- changes after construction ---------------------------------------------------------------


def test_invalid_change_is_undone():
    s = Scene(W=2.0)
    seen = []
    s.param.watch(lambda *ev: seen.extend((e.name, e.new) for e in ev), ["W"])
    with pytest.raises(SceneError, match="W=1.5"):
        s.W = 1.5
    assert s.W == 2.0
    assert seen[-1] == ("W", 2.0)  # watchers end on the restored value
    s.W = 3.0
    assert s.W == 3.0


def test_batched_update_is_all_or_nothing():
    s = Scene(W=2.0)
    with pytest.raises(SceneError, match="x2_offset has 2 entries"):
        s.param.update(n_particles=3, x2_offset=[0.0, 0.0])
    assert (s.n_particles, s.x2_offset) == (2, [])
    with pytest.raises(SceneError, match="N=63"):
        s.param.update(W=1.5, N=63)  # W is stored first, then N refused: W must be undone
    assert (s.W, s.N) == (2.0, 64)
    s.N = 128  # nothing stale is left queued
    assert (s.W, s.N) == (2.0, 128)
    s.param.update(n_particles=3, x2_offset=[0.0, 0.1, -0.1])
    assert s.n_particles == 3 and s.x2_offset == [0.0, 0.1, -0.1]


def test_refusal_inside_batch_call_watchers_restores_the_batch():
    s = Scene(W=2.0)
    seen = []
    s.param.watch(lambda *ev: seen.extend((e.name, e.new) for e in ev), ["W", "N"])
    with param.parameterized.batch_call_watchers(s):
        s.W = 4.0
        with pytest.raises(SceneError, match="N=3"):
            s.N = 3
        assert s.W == 2.0  # already restored, inside the batch
    assert (s.W, s.N) == (2.0, 64)
    assert dict(seen).get("W", 2.0) == 2.0  # watchers end on the restored value, if told at all


def test_a_failed_batch_leaves_nothing_to_undo_later():
    s = Scene(W=2.0)
    with pytest.raises(SceneError):
        s.param.update(W=3.0, N=63)
    s.param.update(W=5.0, N=96)  # valid: the refused batch's W must not come back
    assert (s.W, s.N) == (5.0, 96)
    with pytest.raises(SceneError, match="overlap"):
        s.param.update(W=6.0, dx0=1.0)
    assert (s.W, s.dx0) == (5.0, 4.0)  # the last valid state, not the one before the failed batch


def test_validate_after_discard_events_checks_the_linked_rules():
    s = Scene(W=2.0)
    with param.parameterized.discard_events(s):
        s.W = 1.5  # no watcher runs: the linked rules are not checked here
    with pytest.raises(SceneError, match="too narrow"):
        s.validate()
    s.W = 3.0
    s.validate()
    with pytest.raises(SceneError):
        s.N = 63
    assert s.W == 3.0  # a refusal does not go back past the last valid state


def test_the_scene_leaves_params_private_state_alone():
    import pairflow.solver.scene as scene_module

    source = Path(scene_module.__file__).read_text()
    assert not re.search(r"\.param\._|\._events\b|_state_watchers|_param__private", source)


def test_update_and_replace():
    s = Scene()
    t = s.replace(dx0=10.0, W=13.0)
    assert (t.dx0, t.W, s.dx0, s.W) == (10.0, 13.0, 4.0, 20.0)
    # moving to three centred particles and a narrow channel at once
    s.update(n_particles=3, W=2.0)
    assert (s.n_particles, s.W) == (3, 2.0)
    with pytest.raises(SceneError):
        s.update(W=1.0, dx0=10.0)
    assert (s.W, s.dx0) == (2.0, 4.0)
    with pytest.raises(SceneError, match="'Wdth'"):
        s.update(Wdth=3.0)
    assert s.copy().to_dict() == s.to_dict()


# --- presets --------------------------------------------------------------------------------------


def test_short_branch_preset_starts_across_the_flow():
    c = Scene.presets()["W=13 short branch"].initial_curves()
    ext = c[0].nodes.max(axis=0) - c[0].nodes.min(axis=0)
    np.testing.assert_allclose(ext / 2, [B, A], rtol=1e-9)
    assert c[0].reduced_area == pytest.approx(NU, rel=1e-10)
