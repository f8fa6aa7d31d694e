"""Static typing: the package passes ``mypy --strict`` (pyproject's [tool.mypy]); a typed
user script (tests/typing/user_script.py) passes mypy --strict and pyright --strict, each
of its deliberate misuses rejected by both (an unused ignore is an error); and the
extension's stubs match the compiled module (``mypy.stubtest``)."""

import os
import re
import shutil
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join("tests", "typing", "user_script.py")


def _run(args, tmp_path, **env):
    out = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=600,
                         env={**os.environ, "MYPY_CACHE_DIR": str(tmp_path / "mypy"), **env})
    return out.returncode, out.stdout + out.stderr


def test_package_passes_mypy_strict(tmp_path):
    rc, out = _run([sys.executable, "-m", "mypy"], tmp_path)
    assert rc == 0, out
    assert "Success" in out


def test_user_script_passes_mypy_strict(tmp_path):
    rc, out = _run([sys.executable, "-m", "mypy", "--strict", "--warn-unused-ignores", SCRIPT], tmp_path)
    assert rc == 0, out


# pyright is told the project (-p): it would otherwise take any pyrightconfig.json it finds in
# a folder above the checkout


def _pyright():
    exe = shutil.which("pyright", path=os.path.dirname(sys.executable))
    if exe is None:
        pytest.fail("pyright is a test dependency (pip install '.[test]')")
    return exe


def test_user_script_passes_pyright_strict(tmp_path):
    rc, out = _run([_pyright(), "-p", ROOT, SCRIPT], tmp_path, PYRIGHT_PYTHON_IGNORE_WARNINGS="1")
    assert rc == 0, out
    assert "0 errors" in out


IGNORE = re.compile(r"  # type: ignore\[[a-z-]+\]$")


def test_each_misuse_is_rejected(tmp_path):
    """The check is not vacuous: with every ignore removed, both checkers report an error on
    each misuse line and nowhere else."""
    with open(os.path.join(ROOT, SCRIPT), encoding="utf-8") as f:
        lines = f.read().splitlines()
    marked = {i + 1 for i, line in enumerate(lines) if IGNORE.search(line)}
    assert len(marked) >= 10
    # one file per process: two suites may run side by side in one checkout (CI's wheel runs)
    path = os.path.join(ROOT, "tests", "typing", f"_probe_misuse_{os.getpid()}.py")
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(IGNORE.sub("", line) for line in lines) + "\n")
    try:
        rel = os.path.relpath(path, ROOT)
        rc, out = _run([sys.executable, "-m", "mypy", "--strict", "--warn-unused-ignores", rel], tmp_path)
        flagged = {int(m) for m in re.findall(rf"^{re.escape(rel)}:(\d+): error", out, re.M)}
        assert rc == 1 and flagged == marked, out
        rc, out = _run([_pyright(), "-p", ROOT, rel], tmp_path, PYRIGHT_PYTHON_IGNORE_WARNINGS="1")
        flagged = {int(m) for m in re.findall(rf"{re.escape(os.path.basename(path))}:(\d+):\d+ - error", out)}
        assert rc == 1 and flagged == marked, out
    finally:
        os.unlink(path)


def test_extension_stubs_match(tmp_path):
    rc, out = _run([sys.executable, "-m", "mypy.stubtest", "rbrlg._rbrlg"], tmp_path)
    assert rc == 0, out
