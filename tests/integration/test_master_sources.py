"""cave master against network trackers that start late, freeze, reset and restart (issue 10).

The master keeps its frame clock whatever the tracker does: frames drawn from held poses are
flagged stale (stats rows, FRAME flag), each outage is logged once each way and counted in the
summary, and tracking resumes by itself. Real processes over localhost; the tests wait on log
lines and events, never on sleeps.
"""

from __future__ import annotations

import json

import pytest
import yaml

from cluster.sockets import free_port
from tests.integration.helpers import ROOT, Proc, jsonl
from tests.timing import scaled
from tracking.dtrack_emulator import DTrackEmulator
from tracking.vrpn_emulator import VrpnEmulator


def master_config(tmp_path, **tracking) -> str:
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    data["tracking"].update(tracking)
    data["cluster"].update(master="tcp://127.0.0.1:*", ready="tcp://127.0.0.1:*")
    path = tmp_path / "walls.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def master(tmp_path, config: str, *args: str) -> Proc:
    return Proc("master", "--config", config, "--stats", str(tmp_path / "stats.jsonl"),
                "--summary", str(tmp_path / "summary.json"), *args)  # fmt: skip


@pytest.mark.slow
def test_dtrack_with_no_sender_for_3_s_then_a_sender(tmp_path):
    udp = free_port()
    config = master_config(tmp_path, source="dtrack", udp_port=udp, sensors={"head": 1, "wand": 101})
    m = master(tmp_path, config, "--duration", "7")
    m.expect("tracking stale: no head sample yet")
    with DTrackEmulator(udp, rate_hz=60.0, start_after_s=3.0):
        m.expect("tracking back after", timeout=scaled(20))
        assert m.wait(scaled(30)) == 0, m.text
    rows = jsonl(tmp_path / "stats.jsonl")
    # the frame clock never waited for the tracker: frames went out all through the 3 s of silence
    # with no gap a wait would leave (judged frame by frame, not by a rate the load can move)
    times = [r["publish_t"] for r in rows]
    silent = [r["publish_t"] for r in rows if r["sample_t"] is None]
    assert silent and silent[-1] - silent[0] >= 2.0, (len(silent), silent[:1], silent[-1:])
    assert max(b - a for a, b in zip(times, times[1:], strict=False)) < scaled(0.5)
    stale = [r["tracking_stale"] for r in rows]
    first_live = stale.index(False)
    assert all(stale[:first_live]) and not any(stale[first_live:])  # stale until the sender came
    assert 2.0 * 60 <= first_live <= 4.0 * 60
    assert len({r["sample_t"] for r in rows[first_live:]}) > 100  # poses flow afterwards
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert len(summary["outages"]) == 1 and summary["stale_frames"] == first_live


@pytest.mark.slow
def test_vrpn_server_that_freezes_resets_and_restarts(tmp_path):
    with VrpnEmulator(rate_hz=120.0) as emu:
        config = master_config(tmp_path, source="vrpn", vrpn={"address": f"Tracker0@127.0.0.1:{emu.port}"})
        m = master(tmp_path, config, "--duration", "60")
        try:
            m.expect("tracking back after")  # the first poses
            emu.freeze()
            m.expect("tracking stale: no head sample for", new=True)
            emu.thaw()
            m.expect("tracking back after", new=True)
            emu.reset_clients()
            emu.stop()  # the port refuses for a while: the client keeps trying
            m.expect("tracking stale: no head sample for", new=True)
            emu.start()
            m.expect("tracking back after", timeout=scaled(30), new=True)
            emu.restart()  # on the same port
            emu.freeze()
            m.expect("tracking stale: no head sample for", new=True)
            emu.thaw()
            m.expect("tracking back after", timeout=scaled(30), new=True)
        finally:
            m.kill(sig=15)
        assert m.wait(scaled(30)) == 0, m.text
    assert "Traceback" not in m.text
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert len(summary["outages"]) >= 3
    rows = jsonl(tmp_path / "stats.jsonl")
    stale = sum(r["tracking_stale"] for r in rows)
    assert stale == summary["stale_frames"] and 0 < stale < len(rows) - 30
