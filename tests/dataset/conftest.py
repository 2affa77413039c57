"""Fixtures of the dataset tests: one tiny generated dataset per session (read-only)."""

from __future__ import annotations

import pytest

from tests.dataset.gen_helpers import tiny_dataset, write_route_file


@pytest.fixture(scope="session")
def routes_xml(tmp_path_factory):
    return write_route_file(tmp_path_factory.mktemp("routes") / "tiny.xml")


@pytest.fixture(scope="session")
def tiny(tmp_path_factory, routes_xml):
    """(dataset folder, generation summary) of the tiny dataset."""
    out = tmp_path_factory.mktemp("tiny") / "ds"
    return out, tiny_dataset(out, routes_xml)
