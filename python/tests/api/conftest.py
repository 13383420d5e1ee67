"""Shared fixtures of the Python API tests: the repository root, a fresh
directory per test, and the `long` marker for tests that train for more than
a few seconds (CTest runs them under the label `long`)."""

import os
import sys

import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
sys.path.insert(0, os.path.join(ROOT, "examples"))


def pytest_configure(config):
    config.addinivalue_line("markers", "long: trains for more than a few seconds")


@pytest.fixture
def root():
    return ROOT


@pytest.fixture
def config_path():
    def path(name):
        return os.path.join(ROOT, "configs", name)

    return path
