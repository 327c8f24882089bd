r"""The Euler-angle servo-motor as a registered example, and charts as declared data.

The example ``rigid-body-euler`` declares what the command line used to special-case: its chart
(:math:`\sin\chi_1 = 0` is singular; a run that approaches it stops with a one-line message),
that S is not a Casimir (the discrete-gradient scheme runs split) and the mapped body angular
momentum kept with every run. Each declaration is checked against the physics (the structure
check, the chart's edge, the L-space motion), with negative controls: the L-space body's S *is*
a Casimir, and without the chart the same run does not stop.
"""

from __future__ import annotations

import dataclasses
import json
import math

import jax.numpy as jnp
import numpy as np
import pytest

import metriplectic as mp
from metriplectic import cli
from metriplectic.chart import Chart, ChartError, integrate_in_chart
from metriplectic.checks import check_structure
from metriplectic.zoo import examples, get_example
from metriplectic.zoo import rigid_body_euler as rbe
from metriplectic.zoo.rigid_body import rigid_body

INERTIA = (10.0, 5.0, 1.0)


@pytest.fixture(scope="module")
def euler():
    return get_example("rigid-body-euler")


def test_registered_and_listed(euler, capsys):
    assert euler is rbe.EXAMPLE and "rigid-body-euler" in examples()
    assert get_example("rigid-body").coordinates["euler"] == "rigid-body-euler"
    assert euler.coordinates == get_example("rigid-body").coordinates
    assert cli.main(["examples"]) == 0
    listed = {line.split()[0] for line in capsys.readouterr().out.splitlines()}
    assert {"rigid-body", "rigid-body-euler"} <= listed
    assert cli.main(["examples", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)["examples"]}
    assert set(rows["rigid-body-euler"]["parameters"]) == {"inertia", "gain", "L0", "chi0"}


def test_declared_casimir_property_is_what_the_structure_check_finds(euler):
    """S = C(L^2) is an integral of H but no Casimir of the canonical bracket; in L-space it is
    one (the negative control: the same check passes it there)."""
    for ex in (euler, get_example("rigid-body")):
        system, z0 = ex.build(L0=(0.3, 1.0, 0.2))
        report = check_structure(system, around=z0, n_samples=8, radius=0.05)
        assert report["S Casimir"].passed is ex.entropy_casimir, report.format_table()
        assert report.failed() == ([] if ex.entropy_casimir else ["S Casimir"])
    assert euler.entropy_casimir is False and get_example("rigid-body").entropy_casimir


def test_build_maps_L0_to_the_momenta_and_refuses_the_singular_chart(euler):
    system, z0 = euler.build(chi0=(1.2, 0.3, -0.4), L0=(1.0, 0.1, 0.1))
    assert system.names == rbe.EULER_NAMES
    np.testing.assert_allclose(np.asarray(rbe.body_momentum(z0)), [1.0, 0.1, 0.1], rtol=1e-14)
    with pytest.raises(ValueError, match="chi0.*gimbal lock"):
        euler.build(chi0=(math.pi, 0.0, 0.0))
    with pytest.raises(KeyError, match="valid"):
        euler.build(theta=1.0)


def test_chart_event_stops_the_approach_to_gimbal_lock(euler):
    """A uniform rotation about the body 1-axis along space X has theta = 1 + t/10: the edge
    |sin theta| = 1e-6 is reached at t = (pi - asin(1e-6) - 1)/0.1; adaptive steps jump over
    theta = pi, and the chart must still stop the run there."""
    system, z0 = euler.build(chi0=(1.0, 0.0, 0.0), L0=(1.0, 0.0, 0.0))
    with pytest.raises(rbe.GimbalLockError, match=r"^gimbal lock: sin\(chi1\) reached 1e-06.*"
                       r"at t = 21\.4159") as info:
        euler.integrate(system, z0, 60.0, n_save=600)
    err = info.value
    assert isinstance(err, ChartError) and "\n" not in str(err)
    assert err.t == pytest.approx((math.pi - math.asin(1e-6) - 1.0) / 0.1, abs=1e-6)
    assert err.state[0] == pytest.approx(1.0 + 21.4 / 10, abs=1e-8)  # the last saved row inside
    # negative control: without the declared chart the same run goes through the singular set
    unguarded = dataclasses.replace(euler, chart=None)
    traj = unguarded.integrate(system, z0, 60.0, n_save=600)
    assert traj.t[-1] == 60.0 and float(np.max(traj.z[:, 0])) > math.pi


def test_far_from_the_edge_the_example_is_the_L_space_motion(euler):
    """Negative control of the chart: a run that stays inside is not stopped, and its mapped L
    (a declared derived quantity) follows the L-space integration."""
    system, z0 = euler.build(chi0=(1.2, 0.3, -0.4), L0=(1.0, 0.1, 0.1))
    traj = euler.integrate(system, z0, 20.0, n_save=200)
    ref = mp.integrate(rigid_body(INERTIA, 0.1), (1.0, 0.1, 0.1), 20.0, n_save=200)
    assert set(traj.extras) == {"chi", "p", "L"}
    assert float(np.max(np.abs(traj.extras["L"] - ref.z))) < 1e-8
    assert float(np.max(traj.energy_error())) < 1e-10


def test_split_scheme_is_declared_not_special_cased(euler):
    assert euler.configure("discrete-gradient") == mp.DiscreteGradient(split=True)
    assert euler.configure("dopri8") == "dopri8"
    assert get_example("rigid-body").configure("discrete-gradient") == "discrete-gradient"


def test_cli_name_and_coordinates_give_the_same_run(capsys):
    tail = ["--chi0", "1.2", "0.3", "-0.4", "--L0", "1", "0.1", "0.1", "--t-end", "2",
            "--n-save", "4", "--json"]
    assert cli.main(["simulate", "rigid-body", "--coordinates", "euler", *tail]) == 0
    by_coordinates = json.loads(capsys.readouterr().out)
    assert cli.main(["simulate", "rigid-body-euler", *tail]) == 0
    by_name = _untimed(json.loads(capsys.readouterr().out))
    assert by_name == _untimed(by_coordinates)
    assert by_name["system"] == "rigid-body-euler" and by_name["gain"] == 0.1
    D = np.asarray(rbe.euler_D(jnp.asarray([1.2, 0.3, -0.4])))
    np.testing.assert_allclose(by_name["p"][0], D.T @ [1.0, 0.1, 0.1], rtol=1e-14)
    # --set reaches every declared parameter, the angles included
    assert cli.main(["simulate", "rigid-body-euler", "--set", "chi0=1.2,0.3,-0.4",
                     *tail[4:]]) == 0
    assert _untimed(json.loads(capsys.readouterr().out)) == by_name


def _untimed(run: dict) -> dict:
    """The run's JSON without how long its compiled program ran (``stats``' wall and processor
    seconds), which is no property of the run."""
    for key in ("solve_wall_s", "solve_cpu_s"):
        assert run["stats"].pop(key) >= 0
    return run


def test_cli_chart_edge_is_one_line_naming_the_time(capsys):
    rc = cli.main(["simulate", "rigid-body-euler", "--chi0", "1", "0", "0", "--L0", "1", "0",
                   "0", "--t-end", "60", "--n-save", "600"])
    err = capsys.readouterr().err
    assert rc == 1 and "gimbal lock" in err and "t = 21.4159" in err and err.count("\n") == 1


# ---------------------------------------------------------------------------- charts as data


def _oscillator():
    """q' = p, p' = -q from (0, 1): q = sin t."""
    return mp.MetriplecticSystem(
        J=lambda z, p: jnp.array([[0.0, 1.0], [-1.0, 0.0]]), G=None,
        H=lambda z, p: 0.5 * jnp.sum(z * z), S=lambda z, p: 0.0 * z[0], names=("q", "p"),
        name="oscillator")


def _half_chart(edge: float) -> Chart:
    return Chart(name="q < edge", margin=lambda z, ref: edge - z[..., 0],
                 limit=f"q reached {edge:g}", advice="stay below",
                 describe=lambda z: f"q = {z[0]:.6g}")


@pytest.mark.parametrize("method", ["dopri8", "discrete-gradient"])
def test_generic_chart_stops_at_its_edge(method):
    """The edge q = 1/2 of q = sin t is reached at t = pi/6 (located between saved states to
    the accuracy of linear interpolation, h^2 |q''| / (8 |q'|) < 1e-6 here)."""
    system = _oscillator()
    kw = {"dt": 0.002} if method == "discrete-gradient" else {}
    with pytest.raises(ChartError, match=r"^q reached 0\.5 at t = 0\.5235") as info:
        integrate_in_chart(system, [0.0, 1.0], 2.0, _half_chart(0.5), method=method,
                           n_save=1000, **kw)
    assert info.value.t == pytest.approx(math.pi / 6, abs=1e-6)
    assert info.value.state[0] < 0.5
    # negative control: an edge the motion never reaches does not stop it
    traj = integrate_in_chart(system, [0.0, 1.0], 2.0, _half_chart(1.5), method=method,
                              n_save=1000, **kw)
    assert traj.t[-1] == 2.0
    with pytest.raises(ValueError, match="^z0: outside the q < edge chart"):
        integrate_in_chart(system, [0.7, 1.0], 2.0, _half_chart(0.5), method=method, **kw)
