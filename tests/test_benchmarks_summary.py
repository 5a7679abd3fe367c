"""``python -m benchmarks``' summary: each target met, or missed by how much."""

from benchmarks.__main__ import summary, summary_markdown


def test_summary_says_met_or_missed_by_how_much():
    doc = {
        "scripts": {
            "mc_speed": {"result": {"speedup": {"min_over_presets": 5.0},
                                    "agreement": {"min_over_presets": 0.99}}},
            "can_loop": {"result": {"lockstep": {"speedup": 5.0}}},
            "memory": {"status": "timeout"},
        },
        "total_wall_s": 540.0,
    }  # fmt: skip
    rows = {r["target"].split(",")[0]: r for r in summary(doc)}
    assert rows["Monte Carlo per core"]["met"] is True
    agree = rows["same steps reached as the rtol 1e-9 path (worst preset)"]
    assert agree["met"] is False and agree["missed_by_factor"] == 1.01
    lock = rows["lockstep virtual robot against real time"]
    assert lock["missed_by_factor"] == 4.0 and "profile" in lock["note"]
    assert rows["the whole python -m benchmarks"]["met"] is True
    assert not any("memory" in k for k in rows)  # a script that failed has no row
    md = summary_markdown(summary(doc))
    assert "| lockstep virtual robot against real time | 5 x | 20 x | no (missed by 4.0x) |" in md
