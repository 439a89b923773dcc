"""The documentation site builds with ``mkdocs build --strict`` (any warning fails it): the API
reference renders every public name from its docstring, and the three notebooks run top to
bottom at build time and show their plots. This build is the one place the suite executes the
notebooks (a failing cell fails it: ``allow_errors: false`` in mkdocs.yml)."""

import importlib
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS_PACKAGES = ["mkdocs", "mkdocstrings", "mkdocstrings_handlers.python", "mkdocs_jupyter",
                 "material"]
API_PAGES = {"rrcc_torch": "api/core", "rrcc_torch.envs": "api/envs",
             "rrcc_torch.trainers": "api/trainers"}
NOTEBOOKS = sorted(p.stem for p in (ROOT / "notebooks").glob("*.ipynb"))

pytestmark = pytest.mark.timeout(900)  # the notebooks run inside the build (~90 s on 2 cores)


def _missing(name):
    try:
        return importlib.util.find_spec(name) is None
    except ModuleNotFoundError:
        return True


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    missing = [name for name in DOCS_PACKAGES if _missing(name)]
    if missing:
        pytest.fail(f"the docs packages are not installed ({', '.join(missing)}): install the dev "
                    "extra, pip install -c constraints.txt -e '.[dev]'")
    site_dir = tmp_path_factory.mktemp("site")
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file",
         str(ROOT / "mkdocs.yml"), "--site-dir", str(site_dir)],
        cwd=ROOT, capture_output=True, text=True, timeout=840,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    log = (done.stdout + done.stderr)[-4000:]
    assert done.returncode == 0, f"mkdocs build --strict failed:\n{log}"
    return site_dir


def _page(site, name):
    return (site / name / "index.html").read_text(encoding="utf-8")


@pytest.mark.parametrize("package", API_PAGES)
def test_api_page_documents_every_public_name(site, package):
    html = _page(site, API_PAGES[package])
    names = importlib.import_module(package).__all__
    missing = [name for name in names if f'id="{package}.{name}"' not in html]
    assert not missing, f"docs/{API_PAGES[package]}.md lacks '::: {package}.<name>' for {missing}"
    assert 'doc-section-title">Examples' in html  # the docstrings' examples render as code


@pytest.mark.parametrize("notebook", NOTEBOOKS)
def test_notebook_page_shows_its_executed_outputs(site, notebook):
    html = _page(site, f"notebooks/{notebook}")
    assert "jp-OutputArea-output" in html  # executed at build time: the committed file has none
    assert "data:image/png" in html  # and a plot among the outputs
