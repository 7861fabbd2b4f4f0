"""ament_pep257 docstring checks over the package, its tests, benchmarks and tools."""

from ament_pep257.main import main
import pytest


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = main(argv=['.'])  # test/ is under '.': each file is checked once
    assert rc == 0, 'Found code style errors / warnings'
