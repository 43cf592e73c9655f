import os
import shutil

import pytest

HAVE_YADE = os.path.exists("/usr/bin/python3") and bool(
    __import__("glob").glob("/usr/lib/*-linux-gnu/yade-double/py/yade/__init__.py"))
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def pytest_collection_modifyitems(config, items):
    if HAVE_YADE:
        return
    skip = pytest.mark.skip(reason="YADE is not installed (run ./setup.sh)")
    for it in items:
        if "yade" in it.keywords:
            it.add_marker(skip)


@pytest.fixture
def project_root():
    return ROOT
