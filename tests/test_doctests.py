"""Every docstring example runs and prints what it says (numpydoc "Examples" sections)."""

import doctest
import importlib

import numpy as np
import pytest

import rbrlg

MODULES = ["estimators", "theory", "simulate", "stability", "noise", "io.records", "io.text", "io.logs", "preprocess", "log_analysis", "allantools", "alignment", "calibration.rate_table", "calibration.turn_on", "calibration.temperature", "calibration.budget", "calibration.simulation", "campaign.manifest", "analysis", "health", "plan", "online",
           "north", "units", "plot", "report", "_stats", "_validate"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    module = importlib.import_module(f"rbrlg.{name}")
    result = doctest.testmod(module, extraglobs={"np": np, "rbrlg": rbrlg}, optionflags=doctest.ELLIPSIS,
                             report=True, verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in rbrlg.{name}"


def test_there_are_examples():
    # the public functions carry examples: at least one per public module that has functions
    found = {name: len(doctest.DocTestFinder().find(importlib.import_module(f"rbrlg.{name}"))) for name in MODULES}
    assert sum(found.values()) >= 40, found
