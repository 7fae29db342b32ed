"""Hostile or mistaken inputs to `fit`, `design` and the CSV profile reader (issue 13).

Each case runs the CLI in-process and checks: the exit code (2 for a refusal), exactly
one stderr line without a traceback, and no file left in the output folder or the
current directory (a refusal) — or the warning line (a run that goes on).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from flywheel_mj import cli
from flywheel_mj.effort import read_profile_csv

N = 801
T = np.linspace(0.0, 8.0, N)


def _csv(path, columns: dict) -> str:
    names = list(columns)
    rows = np.column_stack([columns[n] for n in names])
    np.savetxt(path, rows, delimiter=",", header=",".join(names), comments="", fmt="%.17g")
    return str(path)


def _run(capsys, argv):
    code = cli.main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err, err
    return code, lines


def _refused(capsys, tmp_path, argv, needle):
    out = tmp_path / "out"
    before = set(tmp_path.iterdir())
    code, lines = _run(capsys, argv + ["--out", str(out)])
    assert code == 2, lines
    assert len(lines) == 1 and lines[0].startswith("flywheel-mj: error: ") and needle in lines[0], lines
    assert not out.exists()
    assert set(tmp_path.iterdir()) == before          # the cwd (tmp_path): nothing new
    return lines[0]


@pytest.fixture
def cwd(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


# --- fit: identifiability from the Jacobian's rank, not from the residual ----------------

def _summary(out):
    return json.loads((out / "summary.json").read_text())["fit"]["estimates"]


def test_fit_constant_speed_refuses_the_damping_friction_trade_off(cwd, capsys):
    # ω = 5 rad/s held by τ = 0.17 N m: every (b, τ_c) with 5b + τ_c = 0.17 fits exactly
    # (s² = 0), and I does not enter at all: none of the three may get an interval
    data = _csv(cwd / "const.csv", {"t": T, "omega": np.full(N, 5.0), "tau_user": np.full(N, 0.17)})
    code, lines = _run(capsys, ["fit", data, "--out", "out"])
    assert code == 0 and lines == []
    est = _summary(cwd / "out")
    for n in ("damping", "friction"):
        assert not est[n]["identifiable"] and est[n]["value"] is None
        assert "combination of damping, friction" in est[n]["reason"], est[n]["reason"]
    assert "does not depend on inertia" in est["inertia"]["reason"]
    assert est["omega0"]["identifiable"] and math.isclose(est["omega0"]["value"], 5.0, rel_tol=1e-9)


def test_fit_slow_ramp_refuses_the_inertia_friction_trade_off(cwd, capsys):
    # ω = 1 + 0.2 t under τ = I·0.2 + τ_c (b = 0): only I·0.2 + τ_c is fixed. With a slow
    # ramp τ_c dominates the null direction (its share of the old per-row max was > 0.3,
    # I's only 0.09), which let I through with a ±4e-16 interval
    w = 1.0 + 0.2 * T
    data = _csv(cwd / "ramp.csv", {"t": T, "omega": w, "tau_user": np.full(N, 0.18 * 0.2 + 0.4)})
    code, lines = _run(capsys, ["fit", data, "--params", "inertia,friction", "--damping", "0",
                                "--out", "out"])
    assert code == 0 and lines == []
    est = _summary(cwd / "out")
    for n in ("inertia", "friction"):
        assert not est[n]["identifiable"], est[n]
        assert "combination of inertia, friction" in est[n]["reason"]


def test_fit_exact_spin_down_still_identifies_what_it_can(cwd, capsys):
    # the rank test must not refuse an identified parameter of an exact fit
    data = _csv(cwd / "spin.csv", {"t": T, "omega": 10.0 * np.exp(-0.1 * T), "tau_user": np.zeros(N)})
    code, lines = _run(capsys, ["fit", data, "--out", "out"])
    assert code == 0 and len(lines) == 1 and "0 throughout" in lines[0]
    est = _summary(cwd / "out")
    assert est["damping"]["identifiable"]
    assert math.isclose(est["damping"]["value"], 0.1 * 0.18, rel_tol=1e-6)    # b = k·I


def test_fit_without_torque_column_warns_spin_down(cwd, capsys):
    data = _csv(cwd / "spin.csv", {"t": T, "omega": 10.0 * np.exp(-0.1 * T)})
    code, lines = _run(capsys, ["fit", data, "--out", "out"])
    assert code == 0
    assert len(lines) == 1 and lines[0].startswith("flywheel-mj: warning: ")
    assert "no tau_user column" in lines[0] and "spin-down" in lines[0]


# --- fit: memory and time estimated before reading, progress shown ----------------------

def _ramp_trace(path):
    w = 1.0 + 2.0 * T
    return _csv(path, {"t": T, "omega": w, "tau_user": 0.18 * 2.0 + 0.03 * w + 0.4})


def test_fit_refuses_a_trace_too_big_for_memory_before_reading_it(cwd, capsys, monkeypatch):
    data = _ramp_trace(cwd / "ramp.csv")
    import flywheel_mj.fit.data as data_mod

    def no_read(*_a, **_k):                        # the refusal must come before the reading
        raise AssertionError("read_trace called")
    monkeypatch.setattr(data_mod, "read_trace", no_read)
    # limit: the process's base (300 MB) plus less than the 801 rows' share
    monkeypatch.setenv("FLYWHEEL_MJ_MEMORY_LIMIT", str(300e6 + 1e3))
    line = _refused(capsys, cwd, ["fit", data], "of memory, more than the")
    assert "about 801 rows" in line and "FLYWHEEL_MJ_MEMORY_LIMIT" in line


def test_fit_memory_refusal_under_rlimit(cwd, capsys):
    # under an address-space limit just above the current size, the estimate refuses the
    # fit (it would need more than 300 MB beyond the base) without allocating anything big
    import resource
    from flywheel_mj.budget import _address_space
    data = _ramp_trace(cwd / "ramp.csv")
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    resource.setrlimit(resource.RLIMIT_AS, (int(_address_space() + 200e6), hard))
    try:
        _refused(capsys, cwd, ["fit", data], "of memory")
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def test_fit_long_run_warns_and_shows_progress(cwd, capsys, monkeypatch):
    import flywheel_mj.budget as budget
    import flywheel_mj.progress as progress
    from flywheel_mj.fit.estimate import TYPICAL_EVALUATIONS
    data = _ramp_trace(cwd / "ramp.csv")
    monkeypatch.setattr(budget, "LONG_RUN_S", 0.0)      # any fit is "long"
    seen = []

    def bar(total, unit, desc=None):
        seen.append(("open", total, unit))
        return lambda done, tot: seen.append((done, tot))
    monkeypatch.setattr(progress, "bar", bar)
    code, lines = _run(capsys, ["fit", data, "--out", "out"])
    assert code == 0
    assert len(lines) == 1 and lines[0].startswith("flywheel-mj: warning: this fit will take about ")
    assert seen[0] == ("open", TYPICAL_EVALUATIONS, "eval")
    done = [d for d, _ in seen[1:]]
    assert done == sorted(done) and done[-1] == TYPICAL_EVALUATIONS    # closed at the end only
    assert max(done[:-1]) < TYPICAL_EVALUATIONS


def test_fit_size_estimate_reads_head_and_tail_only(tmp_path):
    from flywheel_mj.fit.data import estimate_size
    t = np.arange(200_000) * 1e-3
    data = _csv(tmp_path / "big.csv", {"t": t, "omega": np.ones_like(t)})
    size = estimate_size(data)
    assert abs(size["rows"] / t.size - 1) < 0.1          # rows grow longer: within 10%
    assert math.isclose(size["span_s"], t[-1], rel_tol=1e-12)


# --- design --------------------------------------------------------------------------------

def _disk_mesh(path, *, rotate_to_x=False, shift=(0.0, 0.0, 0.0), scale=1.0):
    import trimesh
    mesh = trimesh.creation.cylinder(radius=0.2, height=0.03, sections=64)
    if rotate_to_x:
        mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    mesh.apply_translation(shift)
    mesh.apply_scale(scale)
    mesh.export(path)
    return str(path)


def test_design_mesh_with_axle_along_x_is_refused(cwd, capsys):
    mesh = _disk_mesh(cwd / "wheel_x.stl", rotate_to_x=True)
    line = _refused(capsys, cwd, ["design", "--shape", "mesh", "--mesh", mesh, "--mass", "9"],
                    "largest moment of inertia about x")
    assert "give --axis x" in line


def test_design_mesh_with_axle_along_x_and_axis_x(cwd, capsys):
    mesh = _disk_mesh(cwd / "wheel_x.stl", rotate_to_x=True)
    code, lines = _run(capsys, ["design", "--shape", "mesh", "--mesh", mesh, "--mass", "9", "--axis", "x",
                                "--out", "out"])
    assert code == 0 and lines == []
    info = json.loads((cwd / "out" / "design.json").read_text())
    # ½MR² of the 64-gon disk: the inscribed polygon's factor 1 − (2/3)sin²(π/64). STL
    # stores float32 coordinates (rounded to 2^-24 relative); I ∝ R² doubles that: 2^-23,
    # times 4 for the sum over the faces
    expect = 0.5 * 9 * 0.2**2 * (1 - 2 / 3 * math.sin(math.pi / 64) ** 2)
    assert math.isclose(info["inertia_trimesh_kg_m2"], expect, rel_tol=2.0**-21)


def test_design_off_axis_mesh_warns(cwd, capsys):
    mesh = _disk_mesh(cwd / "off.stl", shift=(0.05, 0.0, 0.0))
    code, lines = _run(capsys, ["design", "--shape", "mesh", "--mesh", mesh, "--mass", "9", "--out", "out"])
    assert code == 0
    assert len(lines) == 1 and lines[0].startswith("flywheel-mj: warning: ") and "0.05 m off" in lines[0]


def test_design_millimetre_mesh_hints_scale(cwd, capsys):
    mesh = _disk_mesh(cwd / "mm.stl", scale=1000.0)
    line = _refused(capsys, cwd, ["design", "--shape", "mesh", "--mesh", mesh, "--mass", "9"], "inertia")
    assert "the mesh is 400 m across: if it is in millimetres, give --scale 0.001" in line


def test_design_millimetre_mesh_that_builds_warns(cwd, capsys):
    mesh = _disk_mesh(cwd / "mm.stl", scale=1000.0)
    code, lines = _run(capsys, ["design", "--shape", "mesh", "--mesh", mesh, "--mass", "1e-6", "--out", "out"])
    assert code == 0 and len(lines) == 1 and "give --scale 0.001" in lines[0]


@pytest.mark.parametrize("extra", [["--mass", "9"], ["--radius", "0.2"], []])
def test_design_bogus_solve_names_the_accepted_values(cwd, capsys, extra):
    line = _refused(capsys, cwd, ["design", "--shape", "disk", "--target-inertia", "0.2", "--solve", "bogus"]
                    + extra, "--solve must be one of mass, density, radius, thickness")
    assert "'bogus'" in line


def test_design_json_is_strict(cwd, capsys):
    # a mesh wheel has no polygon factor (NaN): written as null, with a note
    mesh = _disk_mesh(cwd / "wheel.stl")
    assert cli.main(["design", "--shape", "mesh", "--mesh", mesh, "--mass", "9", "--out", "out"]) == 0
    text = (cwd / "out" / "design.json").read_text()

    def bad(token):
        raise ValueError(token)
    info = json.loads(text, parse_constant=bad)          # no NaN / Infinity tokens
    assert info["closed_form"]["polygon_factor_minus_1"] is None


# --- CSV profile -----------------------------------------------------------------------------

def test_profile_csv_with_bom_and_columns_swapped(tmp_path):
    plain = tmp_path / "plain.csv"
    plain.write_text("t [s],tau [N m]\n0,0\n1,2\n2,0\n")
    swapped = tmp_path / "swapped.csv"
    swapped.write_bytes("\ufefftau [N m],t [s]\n0,0\n2,1\n0,2\n".encode("utf-8"))
    a, b = read_profile_csv(plain), read_profile_csv(swapped)
    assert a.times == b.times == (0.0, 1.0, 2.0) and a.values == b.values == (0.0, 2.0, 0.0)


def test_profile_csv_swapped_runs_in_simulate(cwd, capsys):
    prof = cwd / "p.csv"
    prof.write_bytes("\ufefftau,t\n0,0\n2,1\n0,2\n".encode("utf-8"))
    code, lines = _run(capsys, ["simulate", "--set", "profile=csv", "--set", f'profile_file="{prof}"',
                                "--set", "t_end=2", "--out", "out"])
    assert code == 0, lines


def test_profile_csv_without_time_column_is_refused(cwd, capsys):
    prof = cwd / "p.csv"
    prof.write_text("a,b\n0,0\n1,2\n")
    _refused(capsys, cwd, ["simulate", "--set", "profile=csv", "--set", f'profile_file="{prof}"'],
             "time column named one of t, time")


def test_profile_error_lists_csv(cwd, capsys):
    _refused(capsys, cwd, ["simulate", "--set", "profile=bogus"], "csv")


# --- fit: what a refusal quotes of the file ------------------------------------------------

def test_fit_of_a_file_whose_first_line_is_megabytes_of_garbage_quotes_a_little(cwd, capsys):
    """A 2 MB first line (cells below the CSV reader's field limit, so the header parser
    sees them): the refusal is one line that quotes at most `QUOTE_CHARS` of any cell and
    says how long it was, not the line."""
    from flywheel_mj.fit.data import QUOTE_CHARS
    rng = np.random.default_rng(3)
    letters = np.frombuffer(b"abcdefghijklmnopqrstuvwxyz ;:!?", dtype=np.uint8)
    cells = [rng.choice(letters, 100_000).tobytes().decode() for _ in range(20)]
    header = "t,omega [" + cells[0] + "]," + ",".join(cells[1:])
    (cwd / "garbage.csv").write_text(header + "\n0,1\n1,2\n")
    assert len(header) > 2_000_000
    line = _refused(capsys, cwd, ["fit", "garbage.csv"], "not understood")
    assert "(100000 characters)" in line and len(line) < 6 * QUOTE_CHARS + 200, len(line)
    # a data cell of garbage: the same cap
    (cwd / "cell.csv").write_text("t,omega\n0," + cells[1] + "\n")
    line = _refused(capsys, cwd, ["fit", "cell.csv"], "not a number")
    assert "(100000 characters)" in line and len(line) < 4 * QUOTE_CHARS + 200, len(line)
