"""Parameters, profiles and the config reader: ranges, vectorized evaluation, clear errors."""

import math

import numpy as np
import pytest

from flywheel_mj.config import load_config, parse_value, to_toml
from flywheel_mj.params import Device, ParameterError, Simulation
from flywheel_mj.profiles import (ConstantPulse, PulseTrain, SinePulse, TrapezoidPulse,
                                  make_profile, seed_workout)


@pytest.mark.parametrize("kwargs,needle", [
    ({"inertia": 0.0}, "inertia"), ({"inertia": -1.0}, "inertia"), ({"damping": -0.1}, "damping"),
    ({"friction": math.nan}, "friction"), ({"pulley_radius": math.inf}, "pulley_radius"),
    ({"inertia": "heavy"}, "inertia"),
])
def test_device_rejects_bad_values_naming_the_parameter(kwargs, needle):
    with pytest.raises(ParameterError, match=needle) as err:
        Device(**kwargs)
    message = str(err.value)
    assert "\n" not in message and "got" in message and "]" in message  # one line, range, value


@pytest.mark.parametrize("kwargs,needle", [
    ({"dt": 0.0}, "dt"), ({"dt": -1e-3}, "dt"), ({"dt": 0.05, "t_end": 0.01}, "dt"),
    ({"integrator": "leapfrog"}, "integrator"), ({"input": "sampled"}, "input"),
])
def test_simulation_rejects_bad_values(kwargs, needle):
    with pytest.raises(ParameterError, match=needle):
        Simulation(**kwargs)


def test_seed_workout_matches_the_tutorial_loop():
    """τ = τ0 sin(π(t − s)/T) inside each rep, zero outside, as the tutorial's scalar loop."""
    prof = seed_workout()
    t = np.arange(8000) * 1e-3
    expected = []
    for ti in t:
        tau = 0.0
        for s in (0.0, 2.5, 5.0):
            if s <= ti <= s + 2.0:
                tau += 1.8 * np.sin(np.pi * (ti - s) / 2.0)
        expected.append(tau)
    np.testing.assert_allclose(prof(t), expected, rtol=0, atol=1e-15)
    assert prof(t.reshape(80, 100)).shape == (80, 100)


def test_pulse_shapes_and_breakpoints():
    trap = TrapezoidPulse(2.0, rise=0.5, hold=1.0, fall=0.5)
    np.testing.assert_allclose(trap.value(np.array([-0.1, 0.25, 1.0, 1.75, 2.0])), [0, 1, 2, 1, 0])
    const = PulseTrain(ConstantPulse(1.0, 1.0), (0.0, 2.0))
    np.testing.assert_array_equal(const(np.array([0.0, 0.999, 1.0, 2.5])), [1, 1, 0, 1])
    assert PulseTrain(trap, (1.0,)).breakpoints() == (1.0, 1.5, 2.5, 3.0)
    assert seed_workout().windows() == ((0.0, 2.0), (2.5, 4.5), (5.0, 7.0))


@pytest.mark.parametrize("pulse", [SinePulse(1.5, 2.0), ConstantPulse(-0.7, 0.8),
                                   TrapezoidPulse(2.0, rise=0.5, hold=1.0, fall=0.5)],
                         ids=["sine", "constant", "trapezoid"])
def test_a_train_skips_only_the_reps_that_add_nothing(pulse):
    """A train evaluates only the reps whose window [s, s + duration] some t reaches: the
    same numbers, bit for bit, as the sum over every rep, at random times and on the
    windows' edges, for any subset of times."""
    train = PulseTrain(pulse, (0.0, 2.5, 5.0), (1.0, 0.9, 0.81))
    rng = np.random.default_rng(3)
    edges = np.array([s + u for s in train.starts for u in (0.0, pulse.duration)])
    t = np.concatenate([rng.uniform(-1.0, 9.0, 400), edges, np.nextafter(edges, -np.inf),
                        np.nextafter(edges, np.inf)])
    every = sum(scale * pulse.value(t - s) for s, scale in zip(train.starts, train.scales))
    np.testing.assert_array_equal(train(t), every)
    for part in (t[:1], t[:3], edges[2:4], t[400:401]):
        every = sum(scale * pulse.value(part - s) for s, scale in zip(train.starts, train.scales))
        np.testing.assert_array_equal(train(part), every)
    assert train(np.array([])).shape == (0,)


def test_reps_and_rest():
    prof = PulseTrain.from_reps(SinePulse(1.0, 2.0), 4, 0.5)
    assert prof.starts == (0.0, 2.5, 5.0, 7.5)


@pytest.mark.parametrize("kwargs,needle", [
    ({"kind": "square"}, "profile"), ({"rep_duration": 0.0}, "rep_duration"),
    ({"rep_starts": [0.0, 1.0]}, "rep_starts"), ({"rep_starts": [-1.0]}, "rep_starts"),
    ({"reps": 2.5, "rest": 1.0}, "reps"), ({"rest": -1.0, "reps": 2}, "rest"),
    ({"amplitude": math.nan}, "amplitude"), ({"kind": "sine", "rise": 0.1}, "rise"),
])
def test_profile_errors(kwargs, needle):
    kind = kwargs.pop("kind", "sine")
    with pytest.raises(ParameterError, match=needle):
        make_profile(kind, **kwargs)


def test_config_file_and_overrides(tmp_path):
    path = tmp_path / "run.toml"
    path.write_text('[device]\ninertia = 0.25\n[workout]\nprofile = "trapezoid"\nreps = 2\nrest = 1.0\n'
                    '[simulation]\nintegrator = "euler"\n')
    cfg = load_config(path, ["damping=0.05", "simulation.input=held", "amplitude=2"])
    assert cfg.device.inertia == 0.25 and cfg.device.damping == 0.05
    assert cfg.sim.integrator == "euler" and cfg.sim.input == "held"
    assert cfg.profile.starts == (0.0, 3.0) and cfg.profile.pulse.amplitude == 2.0
    again = tmp_path / "again.toml"
    again.write_text(to_toml(cfg))
    assert load_config(again) == cfg


@pytest.mark.parametrize("text,needle", [
    ("[device]\nmass = 3\n", "mass"), ("[gadget]\nx = 1\n", "gadget"), ("[device\n", "TOML"),
])
def test_config_errors(tmp_path, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ParameterError, match=needle):
        load_config(path)


def test_set_errors_and_values():
    assert parse_value("[0, 2.5]") == [0, 2.5] and parse_value("rk4") == "rk4"
    with pytest.raises(ParameterError, match="colour"):
        load_config(None, ["colour=red"])
    with pytest.raises(ParameterError, match="KEY=VALUE"):
        load_config(None, ["inertia"])
    with pytest.raises(ParameterError, match="not found"):
        load_config("/nonexistent/x.toml")
