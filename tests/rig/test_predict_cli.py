"""`rig predict`: the model's prediction per condition of a protocol, as a table or JSON."""

from __future__ import annotations

import json
import math

from rig.cli import main
from rig.predict import predict
from rig.protocol import load_protocol
from tests.rig.report_fixtures import DEMO


def test_json_has_every_condition_with_its_interval_gait_and_eigenvalues(tmp_path, capsys):
    argv = ["predict", str(DEMO), "--trials", "12", "--workers", "1", "--json",
            "--cache-dir", str(tmp_path)]  # fmt: skip
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    protocol = load_protocol(DEMO)
    assert doc["seed"] == protocol.seed and doc["executor"] == "in-process"
    assert [c["condition"] for c in doc["conditions"]] == [1, 2]
    for c, cond in zip(doc["conditions"], protocol.conditions, strict=True):
        assert c["label"] == cond.label and c["params"]["l_6_m"] == cond.l_6_m
        assert c["n_trials"] == 12 and c["ci_low"] <= c["p_success"] <= c["ci_high"]
        assert c["stable"] is True and c["speed_m_s"] > 0
        assert len(c["eigenvalues_abs"]) == 6 and c["max_abs_eigenvalue"] < 1
        # the very prediction rig report would use (same cache, same key)
        p = predict(protocol.params_for(cond), protocol.success.min_steps, protocol.launch, 12,
                    protocol.seed, workers=1, cache_dir=tmp_path)  # fmt: skip
        assert p.from_cache and p.p_success == c["p_success"]
        assert list(p.eigenvalues_abs) == c["eigenvalues_abs"]
    # the second run comes from the cache, the same
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out) == doc


def test_table_and_a_condition_without_gait(tmp_path, capsys):
    y = tmp_path / "p.yaml"
    y.write_text(DEMO.read_text().replace("grid: {l_6: [0.17, 0.10]}",
                                          "list: [{l_6: 0.17}, {m_c: 1.0, l_6: 0.3}]"))  # fmt: skip
    assert main(["predict", str(y), "--trials", "6", "--workers", "1", "--no-cache"]) == 0
    out, err = capsys.readouterr()
    assert "P(success)" in out and "no gait" in out and "stable" in out
    assert "computed on in-process" in err
    assert main(["predict", str(y), "--trials", "6", "--workers", "1", "--no-cache",
                 "--json"]) == 0  # fmt: skip
    bad = json.loads(capsys.readouterr().out)["conditions"][1]
    assert bad["walks"] is False and bad["speed_m_s"] is None and bad["eigenvalues_abs"] == []
    assert bad["no_gait_reason"] and not math.isnan(bad["p_success"])
    assert not list(tmp_path.glob("*.json"))  # --no-cache wrote nothing


def test_a_bad_protocol_is_its_problems(tmp_path, capsys):
    y = tmp_path / "p.yaml"
    y.write_text("name: x\n")
    assert main(["predict", str(y)]) == 2
    assert capsys.readouterr().err.strip()
