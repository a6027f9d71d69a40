"""The exporter's solver choice (``--solver dopri5[:tol] | rk4[:substeps]``, pyco/export/solver.py).

References independent of the code under test: the committed FMUs' bytes (the default build must
not move), the RK4 propagator typed here from its definition (a linear model, where one RK4 step is
the 4th-order Taylor polynomial of exp(hA), exactly), and the DOPRI5 FMU at tolerance 1e-10 on the
DFJM closed loop, whose f1 and f2 the RK4 FMU must reproduce (docs/solver.md says why 1e-7).
"""

from __future__ import annotations

import math
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("pymoca")
pytest.importorskip("rumoca")

from pyco.export import Solver, UnsupportedModelError, export_fmu, parse_solver  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
MODELS = Path(__file__).parent / "models"


def _description(fmu: Path) -> str:
    with zipfile.ZipFile(fmu) as z:
        return z.read("modelDescription.xml").decode()


@pytest.fixture(scope="module")
def dfjm_rk4(tmp_path_factory):
    """``dfjm_rk4(n)``: the DFJM FMU with RK4 at n substeps, with the committed role file beside it."""
    out = tmp_path_factory.mktemp("rk4")
    cache: dict[int, Path] = {}

    def build(n: int) -> Path:
        if n not in cache:
            d = out / f"rk4_{n}"
            d.mkdir()
            cache[n] = export_fmu(ROOT / "modelica" / "DFJM.mo", d / "DFJM.fmu", solver=Solver("rk4", substeps=n)).path
            (d / "DFJM.toml").write_bytes((ROOT / "fmus" / "DFJM.toml").read_bytes())
        return cache[n]

    return build


# -- the default build does not move ---------------------------------------------------------------

@pytest.mark.parametrize("text", ["dopri5", "dopri5:1e-10"])  # 1e-10: DFJM's own experiment tolerance
def test_dopri5_at_the_models_tolerance_is_the_committed_fmu(text, tmp_path):
    built = export_fmu(ROOT / "modelica" / "DFJM.mo", tmp_path / "DFJM.fmu", solver=parse_solver(text))
    assert built.path.read_bytes() == (ROOT / "fmus" / "DFJM.fmu").read_bytes()


def test_dopri5_tolerance_is_compiled_in_and_described(tmp_path):
    fmu = export_fmu(ROOT / "modelica" / "Pendulum.mo", tmp_path / "P.fmu", solver=parse_solver("dopri5:1e-6")).path
    md = fmpy.read_model_description(str(fmu))
    assert md.generationTool.endswith(" with solver dopri5:1e-06")
    assert float(md.defaultExperiment.tolerance) == 1e-6
    with zipfile.ZipFile(fmu) as z:
        assert "#define DEFAULT_TOLERANCE 1e-06" in z.read("sources/model.h").decode()


def _theta_steps(fmu: Path, h: float, n: int, tolerance: float | None = None) -> np.ndarray:
    """theta after each of n fmi2DoStep calls of h, through fmpy (not pyco's master)."""
    from fmpy.fmi2 import FMU2Slave

    md = fmpy.read_model_description(str(fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(fmu)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="solver")
    slave.instantiate()
    slave.setupExperiment(tolerance=tolerance, startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    vr = [v.valueReference for v in md.modelVariables if v.name == "theta"]
    out = []
    for k in range(n):
        slave.doStep(k * h, h)
        out.append(slave.getReal(vr)[0])
    slave.terminate()
    slave.freeInstance()
    return np.array(out)


def test_dopri5_compiled_tolerance_acts_like_the_one_set_at_setup(tmp_path):
    """50 ms steps, where DOPRI5's tolerance binds (at 1 ms it never does for DFJM: docs/solver.md)."""
    fmu = export_fmu(ROOT / "modelica" / "DFJM.mo", tmp_path / "DFJM.fmu", solver=parse_solver("dopri5:1e-5")).path
    committed = ROOT / "fmus" / "DFJM.fmu"
    loose = _theta_steps(fmu, 0.05, 40)
    assert np.array_equal(loose, _theta_steps(committed, 0.05, 40, tolerance=1e-5))
    assert 1e-9 < np.abs(loose - _theta_steps(committed, 0.05, 40)).max() < 1e-4


def test_rk4_build_names_its_solver_and_ships_the_wrapper_it_includes(dfjm_rk4):
    fmu = dfjm_rk4(2)
    md = fmpy.read_model_description(str(fmu))
    assert md.generationTool == _description(ROOT / "fmus" / "DFJM.fmu").split('generationTool="')[1].split('"')[0] \
        + " with solver rk4:2"
    assert _description(fmu).count('<File name="fmu_rk4.c"/>\n      <File name="model_functions.c"/>') == 2  # ME, CS
    with zipfile.ZipFile(fmu) as z, zipfile.ZipFile(ROOT / "fmus" / "DFJM.fmu") as ref:
        assert z.read("sources/fmu.c") == ref.read("sources/fmu.c")  # included unchanged
        assert "#define RK4_SUBSTEPS 2" in z.read("sources/model.h").decode()


def test_rk4_fmu_rebuilds_from_its_own_sources(dfjm_rk4, tmp_path):
    """The files SourceFiles lists, compiled from sources/ alone (no -D flags), step like the shipped binary."""
    shipped = dfjm_rk4(2)
    src = tmp_path / "src"
    with zipfile.ZipFile(shipped) as z:
        entries = {n: z.read(n) for n in z.namelist()}
    for name, data in entries.items():
        if name.startswith("sources/"):
            (src / Path(name).name).parent.mkdir(exist_ok=True)
            (src / Path(name).name).write_bytes(data)
    subprocess.run(["gcc", "-shared", "-fPIC", "-O2", "-std=c99", "fmu_rk4.c", "model_functions.c",
                    "-o", "DFJM.so", "-lm"], cwd=src, check=True)
    entries["binaries/linux64/DFJM.so"] = (src / "DFJM.so").read_bytes()
    fmu = tmp_path / "DFJM.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        for name, data in entries.items():
            z.writestr(name, data)
    a = fmpy.simulate_fmu(str(shipped), stop_time=0.5, output_interval=1e-3, start_values={"u": 0.3})
    b = fmpy.simulate_fmu(str(fmu), stop_time=0.5, output_interval=1e-3, start_values={"u": 0.3})
    assert np.array_equal(a["theta"], b["theta"]) and np.array_equal(a["alpha_dot"], b["alpha_dot"])
    assert abs(a["theta"][-1] - a["theta"][0]) > 1e-3  # the input moved the servo: the runs compared something


# -- RK4 is RK4: one step of a linear model is the 4th-order Taylor polynomial of exp(hA) ------------

def _two_mass_affine(F=1.5):
    """The mechanism of tests/export/models/Mechanics.mo, typed by hand: x' = A x + b, x = (x1, v1, x2, v2)."""
    c1, d1, c2, d2, s_rel0, m1, m2 = 40.0, 0.8, 25.0, 0.3, 0.05, 1.0, 0.5
    A = np.array([[0, 1, 0, 0],
                  [-(c1 + c2) / m1, -(d1 + d2) / m1, c2 / m1, d2 / m1],
                  [0, 0, 0, 1],
                  [c2 / m2, d2 / m2, -c2 / m2, -d2 / m2]])
    b = np.array([0, -c2 * s_rel0 / m1, 0, (c2 * s_rel0 + F) / m2])
    return A, b


@pytest.mark.parametrize("substeps", [1, 3])
def test_rk4_steps_a_linear_model_exactly_like_the_rk4_polynomial(built, tmp_path, substeps):
    """The rumoca route (fmu_hybrid.c without events): every communication step is n RK4 steps."""
    fmu = export_fmu(MODELS / "Mechanics.mo", tmp_path / "TwoMass.fmu", model="Mechanics.TwoMass",
                     solver=Solver("rk4", substeps=substeps)).path
    step, stop = 0.01, 1.0
    sig = np.array([(0.0, 1.5), (stop, 1.5)], dtype=[("time", float), ("F", float)])
    res = fmpy.simulate_fmu(str(fmu), stop_time=stop, output_interval=step, input=sig,
                            output=["x1", "b1.v", "x2"], validate=True)
    A, b = _two_mass_affine()
    M = np.zeros((5, 5))  # the affine system as a linear one in (x, 1)
    M[:4, :4], M[:4, 4] = A, b
    hM = M * step / substeps
    P = sum(np.linalg.matrix_power(hM, k) / math.factorial(k) for k in range(5))
    P = np.linalg.matrix_power(P, substeps)
    z = np.array([0.1, 0.0, 0.2, -0.1, 1.0])
    want = [z]
    for _ in range(len(res) - 1):
        want.append(P @ want[-1])
    want = np.array(want)
    for col, i in (("x1", 0), ("b1.v", 1), ("x2", 2)):
        assert np.max(np.abs(res[col] - want[:, i])) < 1e-12 * np.max(np.abs(want[:, i])), col
    # and it is not DOPRI5: the exact solution differs from RK4 by its truncation error
    from scipy.linalg import expm

    exact = np.linalg.matrix_power(expm(M * step), len(res) - 1) @ z
    assert abs(res["x2"][-1] - exact[2]) > 1e-9 / substeps**4


def test_rk4_refuses_models_with_events(tmp_path):
    with pytest.raises(UnsupportedModelError, match=r"event relation.*dopri5"):
        export_fmu(MODELS / "Events.mo", tmp_path / "B.fmu", model="Events.BouncingBall", solver=Solver("rk4"))


@pytest.mark.parametrize("text, message", [
    ("rk4:0", "rk4 substeps must be an integer from 1"),
    ("rk4:x", "must be an integer"),
    ("dopri5:-1", "positive"),
    ("dopri5:abc", "must be a number"),
    ("euler", "unknown solver"),
])
def test_bad_solver_is_one_line_and_status_2(text, message, tmp_path, capsys):
    from pyco.export.__main__ import main

    assert main([str(ROOT / "modelica" / "Pendulum.mo"), "-o", str(tmp_path), "--solver", text]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not list(tmp_path.iterdir())


def test_cli_builds_an_rk4_fmu_and_refuses_events_in_one_line(tmp_path):
    out = tmp_path / "out"
    ok = subprocess.run([sys.executable, "-m", "pyco.export", str(ROOT / "modelica" / "Pendulum.mo"), "-o", str(out),
                         "--solver", "rk4:3"], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert fmpy.read_model_description(str(out / "Pendulum.fmu")).generationTool.endswith(" with solver rk4:3")
    bad = subprocess.run([sys.executable, "-m", "pyco.export", str(MODELS / "Events.mo"), "--model",
                          "Events.BouncingBall", "-o", str(out), "--solver", "rk4"], capture_output=True, text=True)
    assert bad.returncode == 2 and "event relation" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


# -- the DFJM closed loop: f1 and f2 of the RK4 FMU against the DOPRI5 FMU ---------------------------

@pytest.mark.slow
def test_rk4_closed_loop_objectives_match_dopri5(dfjm_rk4):
    """Table 2's points B and C (ARSMC-FBL, the paper's values): f1, f2 within 1e-7 relative at one
    substep per 1 ms step, converging at 4th order (two substeps: 16x closer, within a factor 2)."""
    sys.path.insert(0, str(ROOT / "studies"))
    from table2 import PAPER

    from pyco.dfjm.scenario import Scenario
    from pyco.runners import run_many

    points = {p: {k: v for k, v in PAPER[p].items() if k not in ("f1", "f2")} for p in ("B", "C")}
    plants = {"dopri5": ROOT / "fmus" / "DFJM.fmu", "rk4:1": dfjm_rk4(1), "rk4:2": dfjm_rk4(2)}
    f = {}
    for name, plant in plants.items():
        specs = [Scenario(controller="arsmc-fbl", plant=str(plant)).spec(v, tag=p) for p, v in points.items()]
        for r in run_many(specs):
            assert r.ok, (name, r.tag, r.status)
            f[name, r.tag] = np.array([r.summary.f1, r.summary.f2])
    for p in points:
        ref = f["dopri5", p]
        dev1 = np.abs(f["rk4:1", p] / ref - 1)
        dev2 = np.abs(f["rk4:2", p] / ref - 1)
        assert np.all(dev1 < 1e-7), (p, dev1)
        assert np.all(dev1 > 0), (p, "the RK4 FMU gave DOPRI5's numbers bit for bit: is it RK4?")
        assert np.all((8 < dev1 / dev2) & (dev1 / dev2 < 32)), (p, dev1, dev2)
