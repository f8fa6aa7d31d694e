"""The documentation site (docs/: Sphinx, the API reference from the docstrings by numpydoc,
theory.md by MyST) builds with warnings as errors: every public name is found, every
docstring parses, every documented parameter exists and every parameter is documented."""

import os
import shutil
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_docs_build_without_warnings(tmp_path):
    source = tmp_path / "docs"
    shutil.copytree(os.path.join(ROOT, "docs"), source, ignore=shutil.ignore_patterns("_build", "generated"))
    out = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(source),
                          str(tmp_path / "html")], capture_output=True, text=True, timeout=600,
                         env={**os.environ, "MPLBACKEND": "Agg"})
    assert out.returncode == 0, out.stdout + out.stderr
    page = (tmp_path / "html" / "generated" / "rbrlg.mean_rate.html").read_text(encoding="utf-8")
    assert "Mean estimator of the static rate" in page and "Parameters" in page
    assert (tmp_path / "html" / "theory.html").exists()
    pages = os.listdir(tmp_path / "html" / "generated")
    assert len(pages) >= 55  # one per documented name
