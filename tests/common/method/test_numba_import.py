"""The one importer of numba kernel modules: missing numba, an unwritable cache, other errors."""

from __future__ import annotations

import logging
import os
import sys
import tempfile
import types

import pytest
from numba.core import config

from stereonav.common.method import numba_import


def test_without_numba_the_importer_gives_none_and_says_what_runs_instead(monkeypatch, caplog):
    monkeypatch.setitem(sys.modules, "numba", None)  # "import numba" raises ImportError
    with caplog.at_level(logging.WARNING, logger=numba_import.__name__):
        assert numba_import.import_kernels("json", "the numpy path runs") is None
    assert "numba unavailable" in caplog.text and "the numpy path runs" in caplog.text


def test_an_unwritable_cache_moves_to_a_per_user_temporary_directory(monkeypatch):
    monkeypatch.setattr(config, "CACHE_DIR", config.CACHE_DIR)  # restored after the test
    calls: list[str] = []
    fake = types.ModuleType("fake_kernels")

    def import_module(name: str) -> types.ModuleType:
        calls.append(name)
        if len(calls) == 1:
            raise RuntimeError("cannot cache function 'k': no locator available for file")
        return fake

    monkeypatch.setattr(numba_import.importlib, "import_module", import_module)
    assert numba_import.import_kernels("fake_kernels", "-") is fake
    assert calls == ["fake_kernels", "fake_kernels"]
    expected = os.path.join(tempfile.gettempdir(), f"stereonav-numba-{os.getuid()}")
    assert config.CACHE_DIR == expected
    assert os.path.isdir(expected) and (os.stat(expected).st_mode & 0o777) == 0o700


def test_a_runtime_error_that_is_not_the_cache_is_not_hidden(monkeypatch):
    def import_module(name: str) -> types.ModuleType:
        raise RuntimeError("LLVM ERROR: out of memory")

    monkeypatch.setattr(numba_import.importlib, "import_module", import_module)
    with pytest.raises(RuntimeError, match="out of memory"):
        numba_import.import_kernels("fake_kernels", "-")
