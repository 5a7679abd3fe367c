"""Protocol files: the shipped ones validate; every kind of mistake is one exact line."""

import dataclasses
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml

from drivers.virtual.faults import FaultPlan
from drivers.virtual.realism import Realism
from drivers.virtual.truth import VirtualTruth
from rig.cli import main
from rig.protocol import (
    FIELDS,
    Problem,
    ProtocolError,
    SuccessCriterion,
    load_protocol,
    parse_protocol,
    protocol_from_resolved,
)
from sim_model.launch import SPREADS
from sim_model.params import MODEL1, MODEL2, Range, WalkerParams, range_of

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "protocols").glob("*.yaml"))

BASE = """\
name: t
robot: {preset: model2}
conditions:
  grid: {l_6: [0.10, 0.17]}
repetitions: 2
"""


@pytest.fixture
def write(tmp_path, monkeypatch):
    """Write protocol text to p.yaml in a temporary cwd; return the relative name."""
    monkeypatch.chdir(tmp_path)

    def _write(text: str, name: str = "p.yaml") -> str:
        Path(name).write_text(textwrap.dedent(text))
        return name

    return _write


def problems(path: str) -> list[str]:
    with pytest.raises(ProtocolError) as e:
        load_protocol(path)
    assert str(e.value) == "\n".join(str(p) for p in e.value.problems)
    return [str(p) for p in e.value.problems]


# --- the shipped protocols -------------------------------------------------------------


def test_there_are_shipped_protocols():
    assert {p.name for p in SHIPPED} >= {
        "demo.yaml",
        "paper_model1_vs_model2.yaml",
        "cw_length_sweep.yaml",
    }


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_protocol_validates(path):
    p = load_protocol(path)
    assert p.conditions and p.repetitions >= 1
    assert path.read_text().startswith("#"), "each file starts with comments explaining it"
    for c in p.conditions:
        p.params_for(c)


def test_demo_is_small_and_walks():
    p = load_protocol(ROOT / "protocols/demo.yaml")
    assert p.n_trials <= 8
    assert p.success.max_steps is not None and p.success.max_steps <= 12
    assert p.success.min_steps == 8 and p.success.track_length_m == 6.0
    assert p.warnings() == []  # the track leaves room for min_steps
    assert p.launch_spread == "nominal"  # a hand launch: most walk, some fall
    for c in p.conditions:  # only conditions that have a gait in the model
        w = p.params_for(c)
        assert (w.A_m, w.T_set_s) == (0.08, 0.55)
        assert w.m_c_kg == 0 or (
            w.m_c_kg == 0.05 and 0.10 <= w.l_6_m <= 0.17 and w.theta_c_rad == 1.18
        )


def test_paper_protocol_is_model1_against_model2():
    p = load_protocol(ROOT / "protocols/paper_model1_vs_model2.yaml")
    assert p.order == "randomized-blocks" and p.repetitions >= 20
    assert [p.params_for(c) for c in p.conditions] == [MODEL1, MODEL2]


def test_sweep_protocol_varies_length_at_several_masses():
    p = load_protocol(ROOT / "protocols/cw_length_sweep.yaml")
    assert len({c.m_c_kg for c in p.conditions}) >= 3
    assert len({c.l_6_m for c in p.conditions}) >= 3


def test_every_walker_field_declares_its_range_and_doc():
    for name, f in FIELDS.items():
        assert isinstance(range_of(name), Range) and f.metadata["doc"], name


# --- what a good protocol gives -------------------------------------------------------


def test_defaults(write):
    p = load_protocol(write(BASE))
    assert p.name == "t" and p.preset == "model2" and p.robot_overrides == {}
    assert p.success == SuccessCriterion(8, 4.0, 1.5, 1000) == SuccessCriterion()
    assert (p.controller.A_m, p.controller.T_set_s, p.controller.rate_hz) == (0.08, 0.55, 1000)
    assert (p.order, p.seed, p.retry_aborted, p.model_trials) == ("sequential", 0, 2, 2000)
    assert p.launch_spread == "nominal" and p.launch == SPREADS["nominal"]
    assert p.realism == Realism() and p.faults == FaultPlan()
    assert p.source == "p.yaml" and p.description == ""


def test_grid_is_full_factorial_first_key_slowest(write):
    p = load_protocol(
        write(
            """\
            name: t
            robot: {preset: model2}
            conditions:
              grid: {m_c: [0.05, 0.1], l_6: [0.1, 0.15, 0.17], theta_c: [1.18]}
            repetitions: 1
            """
        )
    )
    got = [(c.index, c.overrides["m_c"], c.overrides["l_6"]) for c in p.conditions]
    assert got == [
        (1, 0.05, 0.1),
        (2, 0.05, 0.15),
        (3, 0.05, 0.17),
        (4, 0.1, 0.1),
        (5, 0.1, 0.15),
        (6, 0.1, 0.17),
    ]
    assert p.conditions[1].label == "m_c=0.05 l_6=0.15 theta_c=1.18"
    assert (p.conditions[1].m_c_kg, p.conditions[1].l_6_m, p.conditions[1].theta_c_rad) == (
        0.05,
        0.15,
        1.18,
    )


def test_list_conditions_any_parameter_field_names_and_labels(write):
    p = load_protocol(
        write(
            """\
            name: t
            robot: {preset: model1, m_l_kg: 0.5, R: 0.45}
            controller: {A: 0.09, T_set: 0.6, K_P: 2500, K_D: 100}
            success: {step_timeout_s: 2.0}
            conditions:
              list:
                - {label: light, m_c_kg: 0.05, l_i6: 0.17, theta_c: 1.18}
                - {m_c: 0.1, A: 0.1, T_set_s: 0.65}
            repetitions: 1
            """
        )
    )
    assert p.robot_overrides == {"m_l": 0.5, "R": 0.45}
    a, b = p.conditions
    assert (a.label, a.overrides) == ("light", {"m_c": 0.05, "l_6": 0.17, "theta_c": 1.18})
    assert b.label == "m_c=0.1 l_6=0.17 theta_c=1.18 A=0.1 T_set=0.65"
    assert p.params_for(a) == WalkerParams(
        m_l_kg=0.5,
        R_m=0.45,
        A_m=0.09,
        T_set_s=0.6,
        K_P_1_s2=2500.0,
        K_D_1_s=100.0,
        step_timeout_s=2.0,
        m_c_kg=0.05,
    )
    pb = p.params_for(b)
    assert (pb.A_m, pb.T_set_s, pb.K_P_1_s2, pb.m_c_kg) == (0.1, 0.65, 2500.0, 0.1)


def test_launch_sigmas_override_the_spread(write):
    p = load_protocol(
        write(BASE + "launch: {spread: small, sigma_dtheta_2_rad_s: 0.3}\n"),
    )
    assert p.launch_spread == "small"
    assert p.launch == dataclasses.replace(SPREADS["small"], sigma_dtheta_2_rad_s=0.3)


def test_virtual_and_faults_sections(write):
    p = load_protocol(
        write(
            BASE
            + "virtual: {length_noise_m: 0.0, force_limit_n: .inf, switch_bounces: 0}\n"
            + "faults: {drop: 0.01, bounce: 1, reset_at_s: 2}\n"
        )
    )
    assert p.realism == Realism(length_noise_m=0.0, force_limit_n=float("inf"), switch_bounces=0)
    assert p.faults == FaultPlan(drop=0.01, bounce=1, reset_at_s=2.0)


def test_exponent_without_a_dot_is_a_number(write):
    # PyYAML reads 1e-3 as a string (YAML 1.1); the protocol takes it as the number
    p = load_protocol(write(BASE + "virtual: {length_noise_m: 1e-3}\n"))
    assert p.realism.length_noise_m == 0.001


def test_summary():
    p = load_protocol(ROOT / "protocols/demo.yaml")
    assert p.summary() == "2 conditions x 3 repetitions = 6 trials (randomized-blocks, seed 7)"


# --- one exact line per problem --------------------------------------------------------


def test_unknown_top_level_key_suggests_the_nearest(write):
    assert problems(write(BASE + "ordr: sequential\n")) == [
        "p.yaml:6: ordr: unknown key; did you mean 'order'?"
    ]


def test_unknown_nested_key_suggests_the_nearest(write):
    path = write(BASE.replace("{preset: model2}", "{preset: model2, m_cc: 0.1}"))
    assert problems(path) == ["p.yaml:2: robot.m_cc: unknown key; did you mean 'm_c'?"]


def test_unknown_key_without_a_near_one_lists_the_valid_keys(write):
    assert problems(write(BASE + "model: {zzz: 1}\n")) == [
        "p.yaml:6: model.zzz: unknown key; valid keys: trials, calibration, disturbance"
    ]


@pytest.mark.parametrize(
    "line, expected",
    [
        (
            "repetitions: three",
            "p.yaml:5: repetitions: expected an integer, got the string 'three'",
        ),
        ("repetitions: 2.5", "p.yaml:5: repetitions: expected an integer, got 2.5"),
        ("repetitions: true", "p.yaml:5: repetitions: expected an integer, got true"),
        ("repetitions: [1]", "p.yaml:5: repetitions: expected an integer, got a list"),
    ],
)
def test_wrong_type(write, line, expected):
    assert problems(write(BASE.replace("repetitions: 2", line))) == [expected]


def test_wrong_type_of_a_number_names_its_unit(write):
    assert problems(write(BASE + "controller: {A: big}\n")) == [
        "p.yaml:6: controller.A: expected a number in m, got the string 'big'"
    ]


def test_out_of_range_grid_value_names_path_index_and_unit(write):
    path = write(BASE.replace("[0.10, 0.17]", "[0.10, 0.17, -0.1]"))
    assert problems(path) == ["p.yaml:4: conditions.grid.l_6[2]: -0.1 is below 0.0 m"]


def test_out_of_range_in_a_block_list_has_the_items_own_line(write):
    text = """\
        name: t
        robot: {preset: model2}
        conditions:
          grid:
            m_c:
              - 0.05
              - 2.5
        repetitions: 2
        """
    assert problems(write(text)) == ["p.yaml:7: conditions.grid.m_c[1]: 2.5 is above 2.0 kg"]


@pytest.mark.parametrize(
    "robot, expected",
    [
        ("m_l: 4.0", "robot.m_l: 4.0 is above 3.5 kg"),
        ("m_2: 1.0", "robot.m_2: 1.0 is below 1.1 kg"),
        ("m_H: 3", "robot.m_H: 3 is above 2.2 kg"),
        ("theta_c: 4", "robot.theta_c: 4 is above pi rad"),
        ("theta_c: -3.2", "robot.theta_c: -3.2 is below -pi rad"),
        ("stroke_m: 0.2", "robot.stroke_m: 0.2 is above 0.12 m"),
        ("R: 0", "robot.R: 0 must be above 0.0 m"),
        ("l_2max: 0.6", "robot.l_2max: 0.6 is above 0.5 m"),
        ("m_c: .nan", "robot.m_c: nan is not a number"),
        ("m_c: .inf", "robot.m_c: inf is not a finite number"),
        ("stance_rule: wait", "robot.stance_rule: 'wait' is not one of finish, hold"),
        ("A: 0.1", "robot.A: not a robot parameter: set it under controller:"),
        ("step_timeout_s: 2", "robot.step_timeout_s: not a robot parameter: set it under success:"),
        ("m_c: 0.1, m_c_kg: 0.1", "robot.m_c_kg: same parameter as m_c (m_c_kg)"),
    ],
)
def test_robot_limits(write, robot, expected):
    path = write(BASE.replace("{preset: model2}", "{preset: model2, " + robot + "}"))
    assert problems(path) == ["p.yaml:2: " + expected]


@pytest.mark.parametrize(
    "section, expected",
    [
        ("controller: {A: 0.2}", "controller.A: 0.2 is above 0.12 m"),
        ("controller: {T_set: 0}", "controller.T_set: 0 must be above 0.0 s"),
        ("controller: {rate_hz: 5000}", "controller.rate_hz: 5000 is above 1000.0 Hz"),
        ("success: {min_steps: 0}", "success.min_steps: 0 is below 1"),
        ("success: {track_length_m: -4}", "success.track_length_m: -4 must be above 0.0 m"),
        ("success: {max_steps: 5}", "success.max_steps: 5 is below min_steps 8"),
        ("retry_aborted: -1", "retry_aborted: -1 is below 0"),
        ("seed: -7", "seed: -7 is below 0"),
        ("model: {trials: 0}", "model.trials: 0 is below 1"),
        ("launch: {sigma_theta_1_rad: -0.1}", "launch.sigma_theta_1_rad: -0.1 is below 0.0 rad"),
        ("virtual: {length_noise_m: -1}", "virtual.length_noise_m: -1 is below 0.0 m"),
        ("virtual: {switch_bounces: 1.5}", "virtual.switch_bounces: expected an integer, got 1.5"),
        (
            "virtual: {control_period_s: 0}",
            "virtual.control_period_s: 0 is below 0.0001 s",
        ),
        ("virtual: {watchdog: 0.02}", "virtual.watchdog: unknown key; did you mean 'watchdog_s'?"),
        ("faults: {delay_s: -1}", "faults.delay_s: -1 is below 0.0 s"),
        ("faults: {bounce: x}", "faults.bounce: expected an integer, got the string 'x'"),
    ],
)
def test_section_limits(write, section, expected):
    assert problems(write(BASE + section + "\n")) == ["p.yaml:6: " + expected]


@pytest.mark.parametrize(
    "line, expected",
    [
        ("order: random", "order: 'random' is not one of sequential, randomized-blocks"),
        (
            "launch: {spread: huge}",
            "launch.spread: 'huge' is not one of none, small, nominal, wide",
        ),
    ],
)
def test_bad_enum_value(write, line, expected):
    assert problems(write(BASE + line + "\n")) == ["p.yaml:6: " + expected]


def test_bad_preset(write):
    path = write(BASE.replace("model2", "model3"))
    assert problems(path) == [
        "p.yaml:2: robot.preset: 'model3' is not one of model1, model2, model1_b, model2_b"
    ]


@pytest.mark.parametrize(
    "faults, expected",
    [
        ("{drop: 1.5}", "faults.drop: fault drop=1.5 is a probability: use 0..1"),
        ("{corrupt: -0.1}", "faults.corrupt: fault corrupt=-0.1 is a probability: use 0..1"),
        ("{bounce: 1, stuck_switch: 3}", "faults.stuck_switch: fault stuck_switch=3: use 1 or 2"),
    ],
)
def test_bad_fault_rate_is_fault_plans_own_message(write, faults, expected):
    got = problems(write(BASE + "faults: " + faults + "\n"))
    assert len(got) == 1 and got[0].startswith("p.yaml:6: " + expected)


def test_yaml_syntax_error_is_one_line_with_its_line(write):
    path = write("name: t\nrepetitions: 2\nrobot: preset: model2\n")
    assert problems(path) == ["p.yaml:3: YAML syntax error: mapping values are not allowed here"]


def test_missing_file(write):
    assert problems("nope.yaml") == ["nope.yaml: no such file"]


def test_empty_file_and_not_a_mapping(write):
    assert problems(write("# nothing\n")) == ["p.yaml: the file is empty"]
    assert problems(write("- a\n- b\n")) == [
        "p.yaml:1: expected a mapping of protocol keys, got a list"
    ]


def test_missing_required_keys(write):
    assert problems(write("name: t\nrobot: {}\n")) == [
        "p.yaml:1: missing required key 'conditions'",
        "p.yaml:1: missing required key 'repetitions'",
        "p.yaml:2: robot: missing required key 'preset'",
    ]


def test_duplicate_key(write):
    assert problems(write(BASE + "repetitions: 3\n")) == [
        "p.yaml:6: repetitions: duplicate key (first on line 5)"
    ]


@pytest.mark.parametrize(
    "conditions, expected",
    [
        ("{}", "p.yaml:3: conditions: give grid: {param: [values...]} or list: [{param: value, "),
        ("{grid: {m_c: [0.1]}, list: []}", "p.yaml:3: conditions: give either grid: or list:"),
        ("{grid: {}}", "p.yaml:3: conditions.grid: needs at least one parameter"),
        ("{grid: {m_c: 0.1}}", "p.yaml:3: conditions.grid.m_c: expected a list of values, got 0.1"),
        ("{grid: {m_c: []}}", "p.yaml:3: conditions.grid.m_c: needs at least one value"),
        ("{grid: {m_c: [0.1, 0.1]}}", "p.yaml:3: conditions.grid.m_c[1]: duplicate value 0.1"),
        (
            "{grid: {step_timeout_s: [1]}}",
            "p.yaml:3: conditions.grid.step_timeout_s: not a condition parameter: "
            "set it under success:",
        ),
        ("{list: []}", "p.yaml:3: conditions.list: needs at least one condition"),
        ("{list: [{label: ''}]}", "p.yaml:3: conditions.list[0].label: expected a non-empty"),
        ("{list: [{m_c: 0.1}, 5]}", "p.yaml:3: conditions.list[1]: expected a mapping, got 5"),
        (
            "{list: [{m_c: 0.1}, {m_c: 0.1}]}",
            "p.yaml:3: conditions.list[1]: condition 2 is the same",
        ),
        (
            "{list: [{label: a}, {label: a, m_c: 0.1}]}",
            "p.yaml:3: conditions.list[1]: condition 2: label 'a' is condition 1's too",
        ),
        ("{list: [{m_cw: 0.1}]}", "p.yaml:3: conditions.list[0].m_cw: unknown key; did you mean"),
    ],
)
def test_condition_problems(write, conditions, expected):
    text = f"name: t\nrobot: {{preset: model2}}\nconditions: {conditions}\nrepetitions: 1\n"
    got = problems(write(text))
    assert len(got) == 1 and got[0].startswith(expected), got


def test_parameters_combined_beyond_the_stroke(write):
    text = """\
        name: t
        robot: {preset: model2, stroke_m: 0.05}
        controller: {A: 0.04}
        conditions:
          list:
            - {A: 0.045}
            - {A: 0.06}
        repetitions: 1
        """
    assert problems(write(text)) == [
        "p.yaml:7: conditions.list[1]: condition 2: A 0.06 m is more than the stroke 0.05 m"
    ]


def test_walker_params_value_error_becomes_a_problem(write, monkeypatch):
    def fussy(self):
        if self.m_c_kg == 0.3:
            raise ValueError("no room for 0.3 kg")

    monkeypatch.setattr(WalkerParams, "__post_init__", fussy)
    path = write(BASE.replace("{l_6: [0.10, 0.17]}", "{m_c: [0.1, 0.3]}"))
    assert problems(path) == [
        "p.yaml:4: conditions.grid: condition 2: cannot build the walker: no room for 0.3 kg"
    ]


def test_all_problems_are_reported_in_file_order(write):
    text = """\
        name: ""
        robot: {preset: model2, m_l: 9}
        controller: {A: 0.5, T_set: -1}
        conditions:
          grid:
            l_6: [0.1, -0.1]
            theta_c: [4]
        repetitons: 3
        order: random
        faults: {drop: 2}
        """
    assert problems(write(text)) == [
        "p.yaml:1: missing required key 'repetitions'",
        "p.yaml:1: name: expected a non-empty string, got the string ''",
        "p.yaml:2: robot.m_l: 9 is above 3.5 kg",
        "p.yaml:3: controller.A: 0.5 is above 0.12 m",
        "p.yaml:3: controller.T_set: -1 must be above 0.0 s",
        "p.yaml:6: conditions.grid.l_6[1]: -0.1 is below 0.0 m",
        "p.yaml:7: conditions.grid.theta_c[0]: 4 is above pi rad",
        "p.yaml:8: repetitons: unknown key; did you mean 'repetitions'?",
        "p.yaml:9: order: 'random' is not one of sequential, randomized-blocks",
        "p.yaml:10: faults.drop: fault drop=2.0 is a probability: use 0..1",
    ]


def test_problem_str():
    assert str(Problem("a.yaml", 3, "x.y[0]", "bad")) == "a.yaml:3: x.y[0]: bad"
    assert str(Problem("a.yaml", 3, "", "bad")) == "a.yaml:3: bad"
    assert str(Problem("a.yaml", None, "", "no such file")) == "a.yaml: no such file"


def test_parse_protocol_names_the_given_file():
    with pytest.raises(ProtocolError) as e:
        parse_protocol("name: t\n", "<stdin>")
    assert str(e.value.problems[0]).startswith("<stdin>:1: missing required key")


# --- resolved form ---------------------------------------------------------------------

FULL = """\
name: full
description: every section set
robot: {preset: model1, m_l: 0.5}
controller: {A: 0.09, T_set: 0.6, rate_hz: 500, K_P: 2500}
success: {min_steps: 6, track_length_m: 3.5, step_timeout_s: 1.2, max_steps: 10}
conditions:
  grid: {m_c: [0.05, 0.1], l_6: [1e-1, 0.17]}
repetitions: 3
order: randomized-blocks
seed: 11
retry_aborted: 0
launch: {spread: wide, sigma_theta_1_rad: 0.02}
model: {trials: 50}
virtual: {length_noise_m: 0.0, force_limit_n: .inf}
faults: {drop: 0.01, bounce: 1, reset_at_s: 2.5}
"""


@pytest.mark.parametrize("path", [*SHIPPED, "FULL"], ids=lambda p: getattr(p, "name", p))
def test_resolved_round_trip_is_exact(path, write):
    """Everything but a virtual robot's hidden truth, which session.yaml never holds
    (the session keeps it in virtual_truth.yaml)."""
    p = load_protocol(write(FULL) if path == "FULL" else path)
    d = p.resolved()
    assert "truth" not in yaml.safe_dump(d)
    p = dataclasses.replace(p, truth=VirtualTruth())
    assert protocol_from_resolved(d) == p
    # through session.yaml: plain YAML types only (safe_dump refuses anything else)
    back = yaml.safe_load(yaml.safe_dump(d, sort_keys=False))
    q = protocol_from_resolved(back)
    assert q == p and q.resolved() == d and hash(q) == hash(p)
    assert [q.params_for(c) for c in q.conditions] == [p.params_for(c) for c in p.conditions]


def test_resolved_fills_every_default(write):
    d = load_protocol(write(BASE)).resolved()
    assert d["controller"] == {
        "A": 0.08,
        "T_set": 0.55,
        "rate_hz": 1000.0,
        "K_P": 3600.0,
        "K_D": 120.0,
    }
    assert d["success"] == {
        "min_steps": 8,
        "track_length_m": 4.0,
        "step_timeout_s": 1.5,
        "max_steps": 1000,
    }
    assert d["conditions"]["list"][0] == {"label": "m_c=0.05 l_6=0.1 theta_c=1.18", "l_6": 0.1}
    assert d["launch"] == {"spread": "nominal", **dataclasses.asdict(SPREADS["nominal"])}
    assert d["virtual"] == dataclasses.asdict(Realism())
    assert d["faults"] == dataclasses.asdict(FaultPlan())
    assert (d["order"], d["seed"], d["retry_aborted"], d["model"]) == (
        "sequential",
        0,
        2,
        {"trials": 2000},
    )
    assert d["source"] == "p.yaml"


def test_resolved_form_is_itself_a_valid_protocol_file(write):
    p = load_protocol(write(FULL))
    d = p.resolved()
    del d["source"]
    q = load_protocol(write(yaml.safe_dump(d, sort_keys=False), "resolved.yaml"))
    assert dataclasses.replace(q, source="p.yaml") == p


def test_from_resolved_validates(write):
    d = load_protocol(write(BASE)).resolved()
    d["repetitions"] = 0
    with pytest.raises(ProtocolError) as e:
        protocol_from_resolved(d)
    assert [str(x) for x in e.value.problems] == ["p.yaml (resolved): repetitions: 0 is below 1"]


# --- rig validate ----------------------------------------------------------------------


def test_rig_validate_ok(capsys):
    assert main(["validate", str(ROOT / "protocols/demo.yaml")]) == 0
    out, err = capsys.readouterr()
    assert out == (
        f"{ROOT / 'protocols/demo.yaml'}: ok: "
        "2 conditions x 3 repetitions = 6 trials (randomized-blocks, seed 7)\n"
    )
    assert err == ""


def test_rig_validate_problems_exit_2_one_line_each(write, capsys):
    path = write(BASE + "ordr: x\nseed: -1\n")
    assert main(["validate", path]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.splitlines() == [
        "p.yaml:6: ordr: unknown key; did you mean 'order'?",
        "p.yaml:7: seed: -1 is below 0",
    ]


def test_rig_validate_missing_file(write, capsys):
    assert main(["validate", "nope.yaml"]) == 2
    assert capsys.readouterr().err == "nope.yaml: no such file\n"


@pytest.mark.parametrize("good", [True, False])
def test_rig_validate_writes_nothing(tmp_path, good):
    src = (ROOT / "protocols/demo.yaml").read_text()
    (tmp_path / "p.yaml").write_text(src if good else src + "bogus: 1\n")
    before = sorted(os.walk(tmp_path))
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    r = subprocess.run(
        [sys.executable, "-m", "rig.cli", "validate", "p.yaml"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert r.returncode == (0 if good else 2), r.stderr
    if good:
        assert r.stdout.startswith("p.yaml: ok: 2 conditions x 3 repetitions = 6 trials")
    else:
        assert r.stderr.splitlines() == [
            f"p.yaml:{src.count(chr(10)) + 1}: bogus: unknown key; valid keys: "
            "name, description, robot, controller, success, conditions, repetitions, order, "
            "seed, retry_aborted, launch, model, virtual, faults, compare, report"
        ]
    assert sorted(os.walk(tmp_path)) == before


# --- rig validate on sixteen distinct bad files: the message, exit 2, nothing written --

BAD_FILES = [
    (BASE.replace("repetitions: 2", "repetitions: three"),
     "p.yaml:5: repetitions: expected an integer, got the string 'three'"),
    (BASE.replace("repetitions: 2", "repetitions: 0"), "p.yaml:5: repetitions:"),
    (BASE.replace("[0.10, 0.17]", "[0.10, 0.17, -0.1]"),
     "p.yaml:4: conditions.grid.l_6[2]: -0.1 is below 0.0 m"),
    (BASE + "model: {zzz: 1}\n",
     "p.yaml:6: model.zzz: unknown key; valid keys: trials, calibration, disturbance"),
    (BASE + "controller: {A: big}\n",
     "p.yaml:6: controller.A: expected a number in m, got the string 'big'"),
    (BASE.replace("{preset: model2}", "{preset: model2, m_l: 4.0}"),
     "p.yaml:2: robot.m_l: 4.0 is above 3.5 kg"),
    (BASE.replace("{preset: model2}", "{preset: model2, theta_c: 4}"),
     "p.yaml:2: robot.theta_c: 4 is above pi rad"),
    (BASE.replace("{preset: model2}", "{preset: model2, stroke_m: 0.2}"),
     "p.yaml:2: robot.stroke_m: 0.2 is above 0.12 m"),
    (BASE.replace("{preset: model2}", "{preset: model2, m_c: .nan}"),
     "p.yaml:2: robot.m_c: nan is not a number"),
    (BASE.replace("{preset: model2}", "{preset: model2, stance_rule: wait}"),
     "p.yaml:2: robot.stance_rule: 'wait' is not one of finish, hold"),
    (BASE.replace("{preset: model2}", "{preset: model2, A: 0.1}"),
     "p.yaml:2: robot.A: not a robot parameter: set it under controller:"),
    (BASE.replace("{preset: model2}", "{preset: model2, R: 0}"),
     "p.yaml:2: robot.R: 0 must be above 0.0 m"),
    (BASE + "order: shuffled\n", "p.yaml:6: order:"),
    (BASE + "faults: {drop: 1.5}\n", "p.yaml:6: faults"),
    (BASE + "virtual: {watchdog: 0.1}\n", "p.yaml:6: virtual.watchdog: unknown key"),
    (BASE.replace("repetitions: 2", "repetitions: [2"), "p.yaml:"),
]  # fmt: skip


@pytest.mark.parametrize("text, expected", BAD_FILES, ids=[str(i) for i in range(len(BAD_FILES))])
def test_rig_validate_rejects_each_bad_file_and_writes_nothing(write, text, expected, capsys):
    from rig.cli import main

    path = write(text)
    before = sorted(p.name for p in Path(".").iterdir())
    assert main(["validate", path]) == 2
    err = capsys.readouterr().err.splitlines()
    assert any(line.startswith(expected) for line in err), err
    assert sorted(p.name for p in Path(".").iterdir()) == before


def test_sixteen_distinct_bad_files() -> None:
    assert len({t for t, _ in BAD_FILES}) >= 16


def test_a_track_too_short_for_min_steps_is_a_warning(write, capsys):
    from rig.cli import main

    path = write(BASE + "success: {min_steps: 8, track_length_m: 3.0}\n")
    assert main(["validate", path]) == 0  # legal, so not an error
    err = capsys.readouterr().err
    assert "warning: success.track_length_m: 3 m may end a walk before min_steps 8" in err


# --- compare: and report: ----------------------------------------------------------------

SWEEP = """\
name: t
robot: {preset: model2}
conditions:
  grid: {m_c: [0.05, 0.5], l_6: [0.05, 0.10, 0.17]}
repetitions: 2
"""


def test_compare_names_conditions_by_label_or_number(write):
    p = load_protocol(
        write(
            SWEEP
            + """\
compare:
  pairs:
    - {a: 3, b: 1, alternative: greater}
    - {a: "m_c=0.5 l_6=0.05 theta_c=1.18", b: 1}
  trends:
    - {vary: l_6}
    - {vary: m_c, reference: 0.05, alternative: less}
report: {equivalence_margin: 0.1}
"""
        )
    )
    labels = [c.label for c in p.conditions]
    pairs = [(x.a, x.b, x.alternative) for x in p.compare.pairs]
    assert pairs == [(labels[2], labels[0], "greater"), (labels[3], labels[0], "two-sided")]
    assert [(t.vary, t.reference, t.alternative) for t in p.compare.trends] == [
        ("l_6", "lowest", "two-sided"),
        ("m_c", 0.05, "less"),
    ]
    assert p.report_settings.equivalence_margin == 0.1
    assert protocol_from_resolved(p.resolved()) == p


def test_without_compare_or_report_the_defaults_hold(write):
    p = load_protocol(write(BASE))
    assert p.compare is None and p.report is None
    assert p.report_settings.equivalence_margin == 0.15
    assert "compare" not in p.resolved() and "report" not in p.resolved()


def test_compare_and_report_mistakes_are_one_line_each(write):
    got = problems(
        write(
            SWEEP
            + """\
compare:
  pairs: [{a: 12, b: 1}, {a: nope, b: 1, alternative: bigger}, {a: 1}, {a: 2, b: 2}]
  trends: [{vary: theta_c}, {vary: l_6, reference: 0.2}, {vary: foo}, {vary: l_6, reference: mid}]
  other: 1
report: {equivalence_margin: 0.7}
"""
        )
    )
    assert got == [
        "p.yaml:7: compare.pairs[0].a: no condition 12: the protocol has 6",
        "p.yaml:7: compare.pairs[1].a: 'nope' is no condition's label (labels: "
        "'m_c=0.05 l_6=0.05 theta_c=1.18', 'm_c=0.05 l_6=0.1 theta_c=1.18', "
        "'m_c=0.05 l_6=0.17 theta_c=1.18', 'm_c=0.5 l_6=0.05 theta_c=1.18', ...; or a number)",
        "p.yaml:7: compare.pairs[1].alternative: 'bigger' is not one of two-sided, greater, less",
        "p.yaml:7: compare.pairs[2]: missing required key 'b'",
        "p.yaml:7: compare.pairs[3]: compares condition 'm_c=0.05 l_6=0.1 theta_c=1.18' with "
        "itself",
        "p.yaml:8: compare.trends[0].vary: theta_c takes one value (1.18) among the conditions "
        "(with a counterweight): nothing to compare",
        "p.yaml:8: compare.trends[1].reference: 0.2 is not one of l_6's values (0.05, 0.1, 0.17)",
        "p.yaml:8: compare.trends[2].vary: 'foo' is not a paper symbol (m_c, l_6, theta_c, m_l, "
        "R, A, T_set, ...) or a WalkerParams field",
        "p.yaml:8: compare.trends[3].reference: 'mid' is not one of lowest, highest",
        "p.yaml:9: compare.other: unknown key; valid keys: pairs, trends",
        "p.yaml:10: report.equivalence_margin: 0.7 is above 0.5",
    ]


def test_shipped_protocols_compare_what_they_are_for():
    paper = load_protocol(ROOT / "protocols/paper_model1_vs_model2.yaml")
    (pair,) = paper.compare.pairs
    assert (pair.a, pair.b, pair.alternative) == (
        paper.conditions[1].label,
        paper.conditions[0].label,
        "greater",
    )
    sweep = load_protocol(ROOT / "protocols/cw_length_sweep.yaml")
    assert [(t.vary, t.reference) for t in sweep.compare.trends] == [("l_6", "lowest")]
