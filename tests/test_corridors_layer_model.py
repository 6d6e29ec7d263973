"""The GV layer model: published parameters, SI conversion, physics checks, CasADi vs generated code."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pedcert.corridors import (
    REGIONS,
    CorridorInputError,
    FoamParameters,
    Impactor,
    layer_force,
    layer_force_function,
    published_parameters,
)
from pedcert.corridors.codegen import generate_python
from pedcert.corridors.layer_model import _generated, layer_config, loading_energy_function
from pedcert.errors import InputError

DEFLECTIONS = np.linspace(0.0, 0.098, 50)  # [m], below the 99 mm end stop


def test_published_parameters_are_si():
    bumper = published_parameters("bumper")
    assert bumper.t1 == pytest.approx(6.337e-5 * 1e9)  # GPa -> Pa
    assert bumper.offset == pytest.approx(0.099)  # mm -> m
    assert bumper.thickness == pytest.approx(1.86e-3)
    assert bumper.density == pytest.approx(70.0)  # kg/mm^3 -> kg/m^3
    assert published_parameters("spoiler").offset == pytest.approx(0.198)
    assert bumper.to_lsdyna_units()["T1"] == pytest.approx(6.337e-5)
    with pytest.raises(dataclasses.FrozenInstanceError):
        bumper.t1 = 1.0


def test_bad_parameters_raise_input_errors_with_the_fix():
    bumper = published_parameters("bumper")
    with pytest.raises(InputError, match="e1 < e2"):
        dataclasses.replace(bumper, e1=0.9, e2=0.5)
    with pytest.raises(CorridorInputError, match="fix:"):
        dataclasses.replace(bumper, t1=-1.0)
    with pytest.raises(CorridorInputError, match="unknown GV region"):
        published_parameters("windscreen")
    with pytest.raises(CorridorInputError, match="radius"):
        Impactor(radius=0.0)


@pytest.mark.parametrize("region", REGIONS)
def test_published_forces_are_of_kn_order_at_50_to_100_mm(region):
    params = published_parameters(region)
    force = layer_force(params, np.array([0.050, 0.075, 0.095]), 0.0, include_end_stop=False)
    assert np.all(force > 150.0) and np.all(force < 1.5e5), f"{region=} {force=} N"
    assert force.max() > 500.0, f"{region=}: below a kN at 50-95 mm: {force} N"


@pytest.mark.parametrize("region", REGIONS)
def test_loading_is_monotone_and_zero_at_zero(region):
    params = published_parameters(region)
    force = layer_force(params, DEFLECTIONS, DEFLECTIONS)
    assert force[0] == 0.0
    assert np.all(np.diff(force) > 0.0), f"{region=}: loading force not increasing"
    assert layer_force(params, -0.01, 0.0) == 0.0


@pytest.mark.parametrize("region", REGIONS)
def test_unloading_dissipates_the_absorbed_fraction(region):
    params = published_parameters(region)
    d_max = 0.080
    grid = np.linspace(0.0, d_max, 4001)
    loading = layer_force(params, grid, grid)
    unloading = layer_force(params, grid, d_max)
    work_in, work_out = np.trapezoid(loading, grid), np.trapezoid(unloading, grid)
    # The unloading branch returns the fraction 1 - AB of the loading energy (trapezoid error of 1e-3).
    assert work_out / work_in == pytest.approx(1.0 - params.absorption, rel=2e-2), f"{region=}"
    assert unloading[-1] == pytest.approx(loading[-1])  # continuous at the turning point
    assert np.all(unloading <= loading + 1e-9)


def test_energy_closed_form_matches_quadrature():
    energy = loading_energy_function()
    for region in REGIONS:
        params = published_parameters(region)
        grid = np.linspace(0.0, 0.09, 20001)
        loading = layer_force(params, grid, grid, include_end_stop=False)
        closed = float(energy(0.09, params.as_vector(), layer_config(region)))
        # The energy uses the unsmoothed kinks: it differs by O(delta^3) from the smoothed force's integral.
        assert closed == pytest.approx(np.trapezoid(loading, grid), rel=5e-3), f"{region=}"


def test_end_stop_only_when_asked():
    params = published_parameters("bumper")
    with_stop = layer_force(params, 0.105, 0.105)
    without = layer_force(params, 0.105, 0.105, include_end_stop=False)
    assert with_stop - without == pytest.approx(5.0e6 * 0.006, rel=1e-6)  # 5 kN/mm beyond 99 mm
    assert layer_force(params, 0.05, 0.05) == layer_force(params, 0.05, 0.05, include_end_stop=False)


def test_a_longer_impactor_pushes_harder():
    params = published_parameters("bumper")
    short = layer_force(params, 0.05, 0.05)
    longer = layer_force(params, 0.05, 0.05, impactor=Impactor(length=0.8))
    assert longer > 1.9 * short


@given(
    d=st.floats(-0.02, 0.2),
    d_max=st.floats(0.0, 0.2),
    region=st.sampled_from(REGIONS),
    stop=st.booleans(),
)
def test_generated_code_matches_the_casadi_function(d, d_max, region, stop):
    params = published_parameters(region)
    reference = float(
        layer_force_function()(d, d_max, params.as_vector(), layer_config(region, include_end_stop=stop))
    )
    scalar = layer_force(params, d, d_max, include_end_stop=stop)
    vector = layer_force(params, np.full(40, d), np.full(40, d_max), include_end_stop=stop)
    np.testing.assert_allclose(scalar, reference, rtol=1e-12, atol=1e-9, err_msg="scalar force [N]")
    np.testing.assert_allclose(vector, reference, rtol=1e-12, atol=1e-9, err_msg="vector force [N]")


def test_vectorised_call_broadcasts_and_checks_finite():
    params = published_parameters("bumper")
    force = layer_force(params, DEFLECTIONS.reshape(5, 10), 0.05)
    assert force.shape == (5, 10)
    with pytest.raises(CorridorInputError, match="finite"):
        layer_force(params, np.array([0.01, np.nan]), 0.0)


@pytest.mark.parametrize("branch", ["loading", "unloading"])
def test_force_gradient_matches_finite_differences(branch):
    function = layer_force_function()
    d, d_max = ca.SX.sym("d"), ca.SX.sym("d_max")
    theta, config = ca.SX.sym("theta", 8), ca.SX.sym("config", 4)
    force = function(d, d_max, theta, config)
    gradient = ca.Function("g", [d, d_max, theta, config], [ca.jacobian(force, ca.vertcat(d, theta))])
    rng = np.random.default_rng(3)
    for region in REGIONS:
        base = published_parameters(region).as_vector()
        cfg = layer_config(region)
        for _ in range(3):
            x = np.concatenate([[rng.uniform(0.01, 0.09)], base * rng.uniform(0.8, 1.2, 8)])
            x[5] = min(x[5], 0.98)  # e2 < 1
            x[7] = min(x[7], 0.98)  # AB < 1
            dmax = 0.0 if branch == "loading" else x[0] * rng.uniform(1.0, 1.01)
            exact = np.array(gradient(x[0], dmax, x[1:], cfg)).ravel()
            fd = np.empty_like(exact)
            for i in range(len(x)):
                step = 1e-6 * abs(x[i])
                up, down = x.copy(), x.copy()
                up[i] += step
                down[i] -= step
                fd[i] = (
                    float(function(up[0], dmax, up[1:], cfg)) - float(function(down[0], dmax, down[1:], cfg))
                ) / (2 * step)
            # Compare sensitivities scaled by each variable: N per relative change of the variable.
            np.testing.assert_allclose(
                exact * x,
                fd * x,
                rtol=1e-4,
                atol=1e-7 * float(function(x[0], dmax, x[1:], cfg)) + 1e-9,
                err_msg=f"{region=} {branch=} d(force)/d(deflection, theta) [N]",
            )


def test_foam_parameters_vector_round_trip():
    params = published_parameters("grill")
    assert params.with_vector(params.as_vector()) == params
    with pytest.raises(CorridorInputError, match="shape"):
        params.with_vector(np.ones(3))
    assert isinstance(params, FoamParameters)


@given(d=st.floats(-0.02, 0.2), region=st.sampled_from(REGIONS), stop=st.booleans())
def test_bound_generated_code_gives_the_same_floats_as_the_full_code(d, region, stop):
    theta = tuple(published_parameters(region).as_vector().tolist())
    config = tuple(layer_config(region, include_end_stop=stop).tolist())
    for name, generated in _generated().items():
        if generated.bind is None:
            continue
        assert generated.bind(theta, config)(d) == generated.scalar(d, theta, config), name


def test_bound_code_only_evaluates_the_branch_it_needs():
    x, p = ca.SX.sym("x"), ca.SX.sym("p")
    # The full code evaluates both branches (math.sqrt of a negative number raises); bind does not.
    function = ca.Function("f", [x, p], [ca.if_else(x > p, ca.sqrt(x - p), ca.log(p - x)) * x])
    evaluate = generate_python(function, invariant=(1,)).bind(1.0)
    for value in (0.25, 0.5, 2.0, 5.0):
        assert evaluate(value)[0] == pytest.approx(float(function(value, 1.0)), rel=1e-15)
