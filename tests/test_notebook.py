"""The notebook runs headless from top to bottom without an error (nbclient + ipykernel)."""

# The GL backend is chosen by conftest.py before anything imports mujoco; the kernel
# inherits MUJOCO_GL from this process, and the notebook also chooses it itself.
import re
from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "flywheel.ipynb"
_EXTRA = 'install the notebook extra: pip install ".[notebook]"'

nbformat = pytest.importorskip("nbformat", reason=f"nbformat is not installed; {_EXTRA}")
nbclient = pytest.importorskip("nbclient", reason=f"nbclient is not installed; {_EXTRA}")
pytest.importorskip("ipykernel", reason=f"ipykernel is not installed; {_EXTRA}")
pytest.importorskip("ipywidgets", reason=f"ipywidgets is not installed; {_EXTRA}")


def _gl_available() -> str | None:
    """None if an offscreen OpenGL context can be made, else the reason it cannot."""
    import mujoco
    try:
        with mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 8, 8) as renderer:
            renderer.render()
    except Exception as err:  # noqa: BLE001 - any failure means no usable GL here
        return f"{type(err).__name__}: {err}"
    return None


def test_notebook_executes_headless_without_error():
    reason = _gl_available()
    if reason is not None:
        pytest.skip(f"the notebook renders a clip and needs an offscreen OpenGL context ({reason}); "
                    "set MUJOCO_GL=egl or osmesa")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    # 15 s per cell: the slowest takes about 1 s (the clip). The limit also caps a wait
    # seen in about a third of the suite's runs: the slider cell's reply reaches the client
    # while it waits on the other socket, and the wait then ends at the limit (60 s by
    # default) with the reply read; the kernel's own timestamps show the cell done in 0.26 s.
    client = nbclient.NotebookClient(nb, timeout=15, kernel_name="python3",
                                     resources={"metadata": {"path": str(NOTEBOOK.parent)}})
    client.execute()  # raises CellExecutionError on the first cell that fails

    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    kinds = {key for o in outputs for key in o.get("data", {})}
    assert "image/png" in kinds                       # the ω(t), P(t) figure
    assert "application/vnd.jupyter.widget-view+json" in kinds  # the sliders
    html = " ".join(o["data"]["text/html"] for o in outputs if "text/html" in o.get("data", {}))
    assert "<table>" in html and "<video" in html     # the per-rep table and the clip
    # the numbers it prints are the package's own run of the same workout (to their digits)
    text = " ".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    found = re.search(r"final ω = (\S+) rad/s, total work (\S+) J", text)
    assert found, text
    from flywheel_mj import Device, Simulation, make_profile, session_metrics, simulate
    traj = simulate(Device(), make_profile("sine", amplitude=1.8, rep_duration=2.0, reps=3, rest=0.5),
                    Simulation(t_end=3 * 2.5))
    assert float(found.group(1)) == pytest.approx(traj.omega[-1], abs=5e-4)
    assert float(found.group(2)) == pytest.approx(session_metrics(traj).work, abs=5e-3)
