import pytest

from tests.stages.export.export_fixtures import exported_dataset


@pytest.fixture(scope="session")
def exported(tmp_path_factory):
    return exported_dataset(tmp_path_factory.mktemp("exported"))
