"""experiments/throughput/substeps.py: the physics_dt 0.02 vs 0.01 probe, in quick mode on single_object."""

from __future__ import annotations

import json
import math
from pathlib import Path

from .conftest import load_script


def _load():
    return load_script("experiments/throughput/substeps.py")


def _run(tmp_path: Path, capsys, *extra: str) -> dict:
    out = tmp_path / f"substeps{len(extra)}.json"
    returned = _load().main(["--quick", "--tasks", "single_object", "--json", str(out), *extra])
    printed = capsys.readouterr().out
    assert "overall:" in printed and "single_object" in printed
    data = json.loads(out.read_text())
    assert data["tasks"].keys() == returned["tasks"].keys() == {"single_object"}
    return data


def test_substeps_probe_quick_json_and_self_comparison(tmp_path, capsys) -> None:
    data = _run(tmp_path, capsys)
    assert data["base_dt"] == 0.01 and data["candidate_dt"] == 0.02 and isinstance(data["adopt"], bool)
    r = data["tasks"]["single_object"]
    assert {"open_loop", "closed_loop", "dr_stress", "throughput", "verdict"} <= r.keys()
    assert r["open_loop"]["initial_obs"]["identical"]  # same seed: same initial states under both dts
    for row in ("candidate", "reference", "noise_floor"):
        c = r["open_loop"][row]
        for key in ("displacement_diff_m", "displacement_diff_rel", "position_gap_end_m"):
            for v in (c[key]["median"], c[key]["p90"], c[key]["max"]):
                assert math.isfinite(v) and v >= 0, (row, key, v)
        assert 0.0 <= c["contact_agreement"] <= 1.0
        assert c["envs_compared"] == data["sizes"]["open_loop_envs"]
    # the scripted pusher does push: every box moves, under both dts
    assert r["open_loop"]["candidate"]["displacement_base_m"]["median"] > 0.5
    assert r["open_loop"]["candidate"]["displacement_other_m"]["median"] > 0.5
    for side in ("base", "candidate"):
        assert 0.0 <= r["closed_loop"][side]["success"] <= 1.0
        assert r["dr_stress"][side]["unstable_total"] >= 0
    rates = r["throughput"]["hl_steps_per_s"]
    assert all(v > 0 for v in rates.values()) and r["throughput"]["ratio"] > 0
    assert set(r["verdict"]["checks"]) >= {"displacement", "contact_agreement", "closed_loop_success"}
    one = r["one_step"]["0.02"]
    assert 0.0 <= one["contact_agreement"] <= 1.0 and one["pushing_env_steps"] > 0
    assert math.isfinite(one["object_step_error_rel_pushing"]["p90"])
    # dt 0.02 is a different simulation: its gaps are not zero (so the zeros below are not a default)
    assert r["open_loop"]["candidate"]["position_gap_end_m"]["max"] > 0
    assert one["object_step_error_m"]["max"] > 0

    # dt 0.01 against itself: the replay reproduces the recorded run exactly
    same = _run(tmp_path, capsys, "--candidate-dt", "0.01", "--no-context")
    s = same["tasks"]["single_object"]
    c = s["open_loop"]["candidate"]
    assert same["candidate_dt"] == 0.01
    assert c["displacement_base_m"]["median"] > 0.5  # a real, contact-rich run
    assert c["displacement_diff_m"]["max"] == 0.0 and c["position_gap_end_m"]["max"] == 0.0
    assert c["position_gap_max_over_episode_m"] == 0.0
    assert c["contact_agreement"] == 1.0 and c["contact_rate_base"] > 0.2
    assert c["displacement_diff_rel"]["max"] == 0.0
    assert s["closed_loop"]["base"]["per_env_success"] == s["closed_loop"]["candidate"]["per_env_success"]
    assert s["dr_stress"]["base"]["unstable_total"] == s["dr_stress"]["candidate"]["unstable_total"]
    one = s["one_step"]["0.01"]  # teacher-forced from the same full state: exact as well
    assert one["object_step_error_m"]["max"] == 0.0 and one["robot_step_error_m"]["max"] == 0.0
    assert one["contact_agreement"] == 1.0 and one["pushing_env_steps"] > 0
    assert s["verdict"]["adopt"] is True
