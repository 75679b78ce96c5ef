"""The notebooks in notebooks/: each runs from top to bottom without an error.

The source of each notebook is its jupytext percent script ``notebooks/NN_name.py``
(``# %%`` cells); the ``.ipynb`` beside it is paired with it (``jupytext --sync``) and
stored without outputs.  Each notebook is executed from its ``.py`` (read by jupytext) with
nbclient in a fresh ``python3`` kernel whose working folder is ``notebooks/``, as
``jupyter execute`` would run it.  The notebooks hold their own checks (``assert`` cells
against the chapter's numbers, the energy budget, the signs of the what-if sweep), so a
notebook that runs is also a notebook whose numbers hold.

The kernel is found by name: ``jupyter_client`` looks for a ``python3`` kernelspec in the
usual folders (``pip install ipykernel`` puts one into the environment's
``share/jupyter/kernels``) and, failing that, falls back to ipykernel's built-in spec, which
starts ``sys.executable -m ipykernel_launcher``.  Nothing is registered globally.

Also checked: each stored ``.ipynb`` has the cells of its ``.py`` and no outputs, the
notebooks use the package's public API only (``import planner`` and the names of
``planner/__init__.py``; the exceptions are named in :data:`NON_PUBLIC`), and
``notebooks/make_figures.py`` draws the chapter figure.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import ast

import jupytext
import nbformat
import pytest
from nbclient import NotebookClient

import planner

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
EXPECTED = (
    "01_chapter2_forces.ipynb",
    "02_first_plan.ipynb",
    "03_world_solar_challenge.ipynb",
    "04_what_if.ipynb",
)
#: Files a notebook needs that may not be in the checkout yet, with the reason to skip.
NEEDS = {
    "03_world_solar_challenge.ipynb": (
        ROOT / "routes" / "wsc.toml",
        "routes/wsc.toml is not present (the multi-day planner and its scenario are not in this checkout yet)",
    ),
}
#: Notebooks whose solve takes most of a minute.
SLOW = {"03_world_solar_challenge.ipynb"}
#: Longest a single cell may run [s].
CELL_TIMEOUT_S = 600
#: Names outside planner/__init__.py a notebook may use, and why.
NON_PUBLIC = {
    ("01_chapter2_forces.py", "planner.physics"): "the chapter's figures are drawn from the physics functions themselves",
}


def _load_module(name: str):
    """Import a script of notebooks/ by path (the folder is not a package)."""
    spec = importlib.util.spec_from_file_location(f"notebooks_{name}", NOTEBOOKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _params():
    found = sorted(path.name for path in NOTEBOOKS.glob("[0-9][0-9]_*.py"))
    return [
        pytest.param(name, id=Path(name).stem, marks=[pytest.mark.slow] if Path(name).with_suffix(".ipynb").name in SLOW else [])
        for name in found
    ]


def test_the_four_notebooks_are_there_with_their_scripts():
    found = sorted(path.name for path in NOTEBOOKS.glob("*.ipynb"))
    assert found == sorted(EXPECTED)
    scripts = sorted(path.name for path in NOTEBOOKS.glob("[0-9][0-9]_*.py"))
    assert scripts == sorted(Path(name).with_suffix(".py").name for name in EXPECTED)
    assert not (NOTEBOOKS / "build_notebooks.py").exists()


@pytest.mark.parametrize("name", _params())
def test_notebook_runs_without_error(name):
    needed = NEEDS.get(Path(name).with_suffix(".ipynb").name)
    if needed is not None and not needed[0].exists():
        pytest.skip(needed[1])
    notebook = jupytext.read(NOTEBOOKS / name)
    client = NotebookClient(
        notebook,
        kernel_name="python3",
        timeout=CELL_TIMEOUT_S,
        resources={"metadata": {"path": str(NOTEBOOKS)}},
    )
    client.execute()  # raises CellExecutionError, with the cell and its traceback, on any error
    errors = [
        output
        for cell in notebook.cells
        for output in cell.get("outputs", [])
        if output.get("output_type") == "error"
    ]
    assert not errors
    # every figure cell produced a picture
    pictures = [
        output
        for cell in notebook.cells
        for output in cell.get("outputs", [])
        if "image/png" in output.get("data", {})
    ]
    assert pictures, f"{name} drew no figure"


@pytest.mark.parametrize("name", EXPECTED)
def test_stored_notebook_is_paired_with_its_script(name):
    """The .ipynb holds the cells of its .py (run ``jupytext --sync notebooks/NN_name.py``)."""
    stored = nbformat.read(NOTEBOOKS / name, as_version=4)
    script = jupytext.read(NOTEBOOKS / Path(name).with_suffix(".py"))
    assert stored.metadata["jupytext"]["formats"] == "ipynb,py:percent"
    pairs = list(zip(stored.cells, script.cells))
    assert len(stored.cells) == len(script.cells), f"{name}: run `jupytext --sync` on its .py"
    for k, (cell, source) in enumerate(pairs):
        assert (cell.cell_type, cell.source) == (source.cell_type, source.source), (
            f"{name} cell {k} differs from its .py; run `jupytext --sync notebooks/{Path(name).with_suffix('.py').name}`"
        )


def _planner_names(path: Path) -> set[str]:
    """The planner names a notebook script uses: ``planner.X`` attributes and imports."""
    tree = ast.parse(jupytext.writes(jupytext.read(path), fmt="py:percent").replace("%matplotlib", "# %matplotlib"))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "planner":
            if node.module != "planner":
                names.add(node.module)
            names.update(f"planner.{alias.name}" for alias in node.names if node.module == "planner")
        elif isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names if alias.name.startswith("planner."))
        elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "planner":
            names.add(f"planner.{node.attr}")
    return names


@pytest.mark.parametrize("name", EXPECTED)
def test_notebook_uses_the_public_api(name):
    script = Path(name).with_suffix(".py").name
    public = {f"planner.{item}" for item in planner.__all__} | {"planner.__version__"}
    used = _planner_names(NOTEBOOKS / script)
    allowed = {key for (notebook, key) in NON_PUBLIC if notebook == script}
    assert used - public - allowed == set(), f"{script} uses names outside planner/__init__.py"


@pytest.mark.parametrize("name", EXPECTED)
def test_stored_notebook_has_no_outputs_and_says_how_to_run(name):
    notebook = nbformat.read(NOTEBOOKS / name, as_version=4)
    nbformat.validate(notebook)
    assert notebook.metadata["kernelspec"]["name"] == "python3"
    for cell in notebook.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None
    first = notebook.cells[0]
    assert first.cell_type == "markdown"
    assert "without outputs" in first.source
    assert f"jupyter execute {name}" in first.source
    assert f"jupytext --sync {Path(name).stem}.py" in first.source


def test_make_figures_draws_the_chapter_figure(tmp_path):
    make_figures = _load_module("make_figures")
    assert make_figures.main(["--out", str(tmp_path), "chapter"]) == 0
    png = tmp_path / "chapter_fig_2_12.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image

    height, width = matplotlib.image.imread(png).shape[:2]
    assert width >= 600 and height >= 400
