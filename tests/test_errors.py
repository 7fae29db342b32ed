"""One error family: every error the package raises on purpose is a `FlywheelError`, and
still the built-in it refines; MuJoCo's spellings of the integrators are accepted."""

import pytest

import flywheel_mj
from flywheel_mj import errors
from flywheel_mj.driver import simulate
from flywheel_mj.params import Device, Simulation


@pytest.mark.parametrize("cls,builtin", [
    (errors.ParameterError, ValueError), (errors.SimulationDiverged, RuntimeError),
    (errors.RenderUnavailable, RuntimeError), (errors.PluginUnavailable, RuntimeError),
    (errors.VideoError, RuntimeError), (errors.ReferenceFailed, RuntimeError)])
def test_every_error_is_a_flywheel_error_and_its_builtin(cls, builtin):
    assert issubclass(cls, errors.FlywheelError) and issubclass(cls, builtin)


def test_the_package_raises_them():
    with pytest.raises(flywheel_mj.FlywheelError, match="inertia must be finite"):
        Device(inertia=-1.0)
    stiff = Device(mode="strap", strap_stiffness=1e8, handle_mass=1e-3)
    with pytest.raises(flywheel_mj.FlywheelError):
        simulate(stiff, sim=Simulation(t_end=0.5, integrator="euler", events="off"))
    from flywheel_mj import env
    environment = env.load("hold_speed", random=0)
    environment.reset()
    with pytest.raises(flywheel_mj.ParameterError, match="action must be finite"):
        environment.step([float("nan")])


@pytest.mark.parametrize("spelling,name", [("RK4", "rk4"), ("Euler", "euler"),
                                           ("implicitfast", "implicitfast"), ("DISCRETE", "discrete")])
def test_integrators_in_mujocos_spellings(spelling, name):
    assert Simulation(integrator=spelling).integrator == name


def test_the_one_number_validator():
    """`params.check_number` serves every validator of the package (Device and Simulation
    fields, profiles, drives, tasks, the wheel designer, population specs)."""
    import math
    from flywheel_mj.params import check_number
    assert check_number("x", 3, 0.0, 10.0) == 3.0
    with pytest.raises(flywheel_mj.ParameterError, match=r"^x must be a number in \[0, 10\] kg \(got True\)$"):
        check_number("x", True, 0.0, 10.0, unit="kg")
    with pytest.raises(flywheel_mj.ParameterError, match=r"^x must be finite and in \(0, 10\] \(got nan\)$"):
        check_number("x", math.nan, 0.0, 10.0, low_open=True)
    with pytest.raises(flywheel_mj.ParameterError, match=r"^x must be finite and in \[0, inf\) kg \(got -1\)$"):
        check_number("x", -1, 0.0, math.inf, unit="kg")
    with pytest.raises(flywheel_mj.ParameterError, match=r"^x must be a finite number \(got inf\)$"):
        check_number("x", math.inf)
    with pytest.raises(flywheel_mj.ParameterError, match="pulley_mass must be finite and in"):
        from flywheel_mj.design.mjcf import check_mass
        check_mass(-1.0)


def test_every_error_class_the_readme_names_imports_from_the_package():
    """The seven classes a caller catches, importable from `flywheel_mj` itself (and the
    same classes as `flywheel_mj.errors`')."""
    names = ("FlywheelError", "ParameterError", "SimulationDiverged", "RenderUnavailable",
             "PluginUnavailable", "VideoError", "ReferenceFailed")
    for name in names:
        assert getattr(flywheel_mj, name) is getattr(errors, name), name
        assert name in flywheel_mj.__all__


def test_the_one_count_validator():
    """`params.check_integer` serves every count of the package (reps, sections, spokes,
    seeds, workers, population options, frame sizes)."""
    import numpy as np
    from flywheel_mj.params import check_integer
    assert check_integer("n", 3, 1) == 3 and check_integer("n", np.int64(3), 1, 5) == 3
    assert check_integer("reps", 4.0, 1, 10, whole_floats=True) == 4
    for bad, kw, text in [(True, {}, r"^n must be an integer ≥ 1 \(got True\)$"),
                          (2.0, {}, r"^n must be an integer ≥ 1 \(got 2.0\)$"),
                          (0, {}, r"^n must be an integer ≥ 1 \(got 0\)$"),
                          (9, {"high": 8}, r"^n must be an integer in \[1, 8\] \(got 9\)$"),
                          (2.5, {"whole_floats": True}, r"^n must be a whole number ≥ 1 \(got 2.5\)$"),
                          (float("nan"), {"whole_floats": True}, r"must be a whole number"),
                          (0, {"why": "none is no wheel"}, r"\(got 0; none is no wheel\)$")]:
        with pytest.raises(flywheel_mj.ParameterError, match=text):
            check_integer("n", bad, 1, **kw)
    from flywheel_mj.person import Person
    from flywheel_mj.profiles import PulseTrain, SinePulse
    from flywheel_mj.studies.parallel import check_workers
    for call in (lambda: Person(reps=2.5), lambda: PulseTrain.from_reps(SinePulse(1.0, 1.0), -1, 1.0),
                 lambda: check_workers(0)):
        with pytest.raises(flywheel_mj.ParameterError, match="must be"):
            call()
