"""The endpoints file (cluster/endpoints.py): written whole by a master, read by its walls."""

from __future__ import annotations

import pytest

from cluster.endpoints import EndpointsError, wait_for_endpoints, write_endpoints


def test_what_a_master_writes_its_walls_read(tmp_path):
    path = tmp_path / "endpoints.json"
    write_endpoints(str(path), ("tcp://127.0.0.1:5001", "tcp://127.0.0.1:5002"))
    assert wait_for_endpoints(str(path), timeout=0.0) == ("tcp://127.0.0.1:5001", "tcp://127.0.0.1:5002")
    assert not (tmp_path / "endpoints.json.part").exists()


def test_no_file_in_time_is_one_error_naming_it(tmp_path):
    path = tmp_path / "missing.json"
    with pytest.raises(EndpointsError, match=r"--master-endpoints .*missing\.json: no master wrote its addresses"):
        wait_for_endpoints(str(path), timeout=0.0)
