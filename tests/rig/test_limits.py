"""Caps: every protocol that validates finishes; every file that is not one is one line.

Each cap is tested at its edge through ``rig validate`` (just inside passes, just outside
fails with the key path and the line), and so are the pathological files the caps exist
for: a step timeout of 1e308 s, 10^8 spurious strikes, a 1 ns control period, 10^9
repetitions, a 1000 x 1000 x 1000 grid, and YAML that is not a protocol at all.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import textwrap
from pathlib import Path

import pytest
import yaml

import rig.plan
import rig.protocol as rp
import rig.protocol.conditions as rc
import rig.protocol.data
import rig.protocol.schema
import rig.yamlcheck
from drivers.virtual.faults import FAULT_LIMITS, FaultPlan
from drivers.virtual.realism import REALISM_LIMITS, Limit, Realism
from rig.cli import main
from rig.monitor import TrialMonitor
from rig.protocol import (
    FIELDS,
    MAX_CONDITIONS,
    MAX_STEPS,
    MAX_WALK_S,
    load_protocol,
)
from rig.session import SessionError, new_session_dir, session_id
from rig.yamlcheck import MAX_FILE_BYTES, MAX_PROBLEMS, MAX_YAML_DEPTH, MAX_YAML_NODES

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "protocols").glob("*.yaml"))

BASE = """\
name: t
robot: {preset: model2}
conditions:
  grid: {l_6: [0.10, 0.17]}
repetitions: 2
"""
"""A valid protocol; a section appended to it is on line 6."""


@pytest.fixture
def validate(tmp_path, monkeypatch, capsys):
    """``rig validate`` on text (or bytes) written to p.yaml in a temporary cwd, in
    process: (exit status, stdout lines, stderr lines)."""
    monkeypatch.chdir(tmp_path)

    def run(content: str | bytes | None, name: str = "p.yaml") -> tuple[int, list, list]:
        if isinstance(content, bytes):
            Path(name).write_bytes(content)
        elif content is not None:
            Path(name).write_text(textwrap.dedent(content), encoding="utf-8")
        status = main(["validate", name])
        out, err = capsys.readouterr()
        assert "Traceback" not in out + err
        return status, out.splitlines(), err.splitlines()

    return run


def rejected(validate, content, name: str = "p.yaml") -> list[str]:
    """The problem lines of a rejected file: exit 2, nothing on stdout, each line
    ``file[:line]: message``."""
    status, out, err = validate(content, name)
    assert status == 2 and out == [], (status, out, err)
    assert err and all(re.match(rf"{re.escape(name)}(:\d+)?: \S", line) for line in err), err
    return err


def accepted(validate, content) -> str:
    status, out, err = validate(content)
    assert status == 0, err
    assert len(out) == 1 and out[0].startswith("p.yaml: ok: "), out
    return out[0]


def values(n: int, step: float, start: float = 0.0, digits: int = 4) -> str:
    return ", ".join(str(round(start + i * step, digits)) for i in range(n))


# --- every cap at its edge ---------------------------------------------------------------

#: (id, protocol text for a value, just inside, just outside, the outside's problem line)
CAPS = [
    ("repetitions", lambda v: BASE.replace("repetitions: 2", f"repetitions: {v}"), 1000, 1001,
     "p.yaml:5: repetitions: 1001 is above 1000"),
    ("trials", lambda n: (
        f"name: t\nrobot: {{preset: model2}}\nconditions:\n"
        f"  grid: {{l_6: [{values(n, 0.01, 0.01)}]}}\nrepetitions: 1000\n"), 10, 11,
     "p.yaml:5: repetitions: 11 conditions x 1000 = 11000 trials; at most 10000 in a session"),
    ("grid", lambda n: (
        f"name: t\nrobot: {{preset: model2}}\nconditions:\n"
        f"  grid: {{m_c: [{values(10, 0.1, 0.1)}], l_6: [{values(n, 0.0025)}]}}\nrepetitions: 1\n"),
     100, 101, "p.yaml:4: conditions.grid: 10 x 101 = 1010 conditions; at most 1000"),
    ("list", lambda n: (
        "name: t\nrobot: {preset: model2}\nconditions:\n  list: ["
        + ", ".join(f"{{m_c: {round(i * 0.001, 3)}}}" for i in range(n)) + "]\nrepetitions: 1\n"),
     1000, 1001, "p.yaml:4: conditions.list: 1001 conditions; at most 1000"),
    ("max_steps", lambda v: BASE + f"success: {{max_steps: {v}}}\n", 1000, 1001,
     "p.yaml:6: success.max_steps: 1001 is above 1000"),
    ("min_steps", lambda v: BASE + f"success: {{min_steps: {v}, track_length_m: 100}}\n", 1000,
     1001, "p.yaml:6: success.min_steps: 1001 is above 1000"),
    ("step_timeout_s-high", lambda v: BASE + f"success: {{step_timeout_s: {v}}}\n", 10, 10.01,
     "p.yaml:6: success.step_timeout_s: 10.01 is above 10.0 s"),
    ("step_timeout_s-low", lambda v: BASE + f"success: {{step_timeout_s: {v}}}\n", 0.2, 0.19,
     "p.yaml:6: success.step_timeout_s: 0.19 is below 0.2 s"),
    ("track_length_m", lambda v: BASE + f"success: {{track_length_m: {v}}}\n", 100, 100.1,
     "p.yaml:6: success.track_length_m: 100.1 is above 100.0 m"),
    ("model.trials", lambda v: BASE + f"model: {{trials: {v}}}\n", 1_000_000, 1_000_001,
     "p.yaml:6: model.trials: 1000001 is above 1000000"),
    ("retry_aborted", lambda v: BASE + f"retry_aborted: {v}\n", 10, 11,
     "p.yaml:6: retry_aborted: 11 is above 10"),
    ("seed", lambda v: BASE + f"seed: {v}\n", 2**63 - 1, 2**63,
     f"p.yaml:6: seed: {2**63} is above {2**63 - 1}"),
    ("name", lambda n: BASE.replace("name: t", "name: " + "n" * n), 100, 101,
     "p.yaml:1: name: 101 characters; at most 100"),
    ("label", lambda n: (
        "name: t\nrobot: {preset: model2}\nconditions:\n"
        f"  list: [{{label: {'x' * n}, m_c: 0.1}}]\nrepetitions: 1\n"), 100, 101,
     "p.yaml:4: conditions.list[0].label: 101 characters; at most 100"),
]  # fmt: skip


@pytest.mark.parametrize("make, inside, outside, expected", [c[1:] for c in CAPS],
                         ids=[c[0] for c in CAPS])  # fmt: skip
def test_each_cap_inside_passes_outside_fails_with_key_and_line(
    validate, make, inside, outside, expected
):
    accepted(validate, make(inside))
    assert rejected(validate, make(outside)) == [expected]


def _edges(limits: dict[str, Limit], section: str):
    """(field, written value, accepted?, the problem line's start) at each end of a range."""
    for key, lim in limits.items():
        at = f"p.yaml:6: {section}.{key}: "
        probability = section == "faults" and key in ("drop", "delay", "corrupt", "duplicate")
        if section == "faults" and key == "stuck_switch":
            yield key, "2", True, ""
            yield key, "3", False, at + "fault stuck_switch=3: use 1 or 2"
            continue
        if probability:
            yield key, "1.0", True, ""
            yield key, "1.01", False, at + f"fault {key}=1.01 is a probability: use 0..1"
            yield key, "-0.01", False, at + f"fault {key}=-0.01 is a probability: use 0..1"
            continue
        if math.isinf(lim.hi):
            yield key, ".inf", True, ""
        else:
            yield key, repr(lim.hi), True, ""
            over = lim.hi + 1 if lim.integer else lim.hi * 1.01
            yield key, repr(over), False, at + f"{over!r} is above "
        if lim.inf_is_none:
            yield key, ".inf", True, ""
        if lim.lo_open:
            yield key, "1e-06", True, ""
            yield key, "0", False, at + "0 must be above "
        elif lim.lo > 0:
            yield key, repr(lim.lo), True, ""
            yield key, repr(lim.lo * 0.99), False, at + f"{lim.lo * 0.99!r} is below "
        else:
            yield key, "0", True, ""
            under = -1 if lim.integer else -0.001
            yield key, repr(under), False, at + f"{under!r} is below "
        yield key, ".nan", False, at + ("expected an integer" if lim.integer else "nan is not")


EDGES = [("virtual", *e) for e in _edges(REALISM_LIMITS, "virtual")] + [
    ("faults", *e) for e in _edges(FAULT_LIMITS, "faults")
]


@pytest.mark.parametrize(
    "section, key, written, ok, expected",
    EDGES,
    ids=[f"{s}.{k}={w}" for s, k, w, _, _ in EDGES],
)
def test_each_virtual_and_fault_range_at_its_edges(validate, section, key, written, ok, expected):
    text = BASE + f"{section}: {{{key}: {written}}}\n"
    if ok:
        accepted(validate, text)
    else:
        got = rejected(validate, text)
        assert len(got) == 1 and got[0].startswith(expected), got


def test_every_realism_and_fault_field_has_a_documented_range():
    assert set(REALISM_LIMITS) == {f.name for f in dataclasses.fields(Realism)}
    assert set(FAULT_LIMITS) == {f.name for f in dataclasses.fields(FaultPlan)}
    assert all(lim.why for lim in [*REALISM_LIMITS.values(), *FAULT_LIMITS.values()])
    Realism(), Realism.ideal(), FaultPlan()  # the defaults are inside


def _outside(lim: Limit) -> list[float | int]:
    out: list[float | int] = [math.nan, -math.inf]
    if not math.isinf(lim.hi):
        out.append(lim.hi + 1 if lim.integer else lim.hi * 1.01)
    if not lim.inf_is_none and not math.isinf(lim.hi):
        out.append(math.inf)
    out.append(lim.lo if lim.lo_open else (lim.lo - 1 if lim.integer else lim.lo * 0.99 - 1e-3))
    return out


CLASS_CASES = [
    (cls, key, v)
    for cls, limits in ((Realism, REALISM_LIMITS), (FaultPlan, FAULT_LIMITS))
    for key, lim in limits.items()
    for v in _outside(lim)
]


@pytest.mark.parametrize(
    "cls, key, value", CLASS_CASES, ids=[f"{c.__name__}.{k}={v}" for c, k, v in CLASS_CASES]
)
def test_realism_and_fault_plan_refuse_out_of_range_values_in_one_line(cls, key, value):
    with pytest.raises(ValueError) as e:
        cls(**{key: value})
    msg = str(e.value)
    assert "\n" not in msg and key in msg, msg


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--realism", "can_latency_s=inf"], "realism.can_latency_s=inf is out of range"),
        (["--realism", "control_period_s=1e-9"], "realism.control_period_s=1e-09 is out of"),
        (["--realism", "watchdog_s=nan"], "realism.watchdog_s=nan is not a number"),
        (["--inject", "bounce=100000000"], "fault bounce=100000000 is out of range: use 0..100"),
        (["--inject", "reset_at_s=-1"], "fault reset_at_s=-1.0 is out of range"),
    ],
)
def test_rig_virtual_board_refuses_out_of_range_settings_in_one_line(capsys, argv, needle):
    assert main(["virtual-board", "--slcan", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err, err


# --- the pathological protocols the caps exist for -----------------------------------------


@pytest.mark.parametrize(
    "section, expected",
    [
        ("success: {step_timeout_s: 1e308}", "success.step_timeout_s: 1e308 is above 10.0 s"),
        ("success: {step_timeout_s: .inf}", "success.step_timeout_s: inf is not a finite number"),
        ("success: {track_length_m: .inf}", "success.track_length_m: inf is not a finite number"),
        ("faults: {bounce: 1e8}", "faults.bounce: 1e8 is above 100"),
        ("faults: {bounce: 100000000}", "faults.bounce: 100000000 is above 100"),
        ("virtual: {control_period_s: 1e-9}", "virtual.control_period_s: 1e-9 is below 0.0001 s"),
        ("virtual: {can_latency_s: .inf}", "virtual.can_latency_s: inf is not a finite number"),
        ("faults: {reset_at_s: .nan}", "faults.reset_at_s: nan is not a number"),
        ("faults: {delay_s: 1e9}", "faults.delay_s: 1e9 is above 1.0 s"),
        ("seed: 1e30", "seed: 1e30 is above 9223372036854775807"),
        ("model: {trials: 1e12}", "model.trials: 1e12 is above 1000000"),
    ],
)
def test_pathological_values_are_refused(validate, section, expected):
    assert rejected(validate, BASE + section + "\n") == ["p.yaml:6: " + expected]


@pytest.mark.parametrize("reps", ["1e9", "1000000000"])
def test_a_billion_repetitions_are_refused(validate, reps):
    assert rejected(validate, BASE.replace("repetitions: 2", f"repetitions: {reps}")) == [
        f"p.yaml:5: repetitions: {reps} is above 1000"
    ]


def test_an_integer_written_with_an_exponent_is_an_integer(validate):
    accepted(validate, BASE.replace("repetitions: 2", "repetitions: 1e1"))
    assert load_protocol("p.yaml").repetitions == 10


GRID_1000_CUBED = (
    "name: t\nrobot: {preset: model2}\nconditions:\n  grid:\n"
    f"    m_c: [{values(1000, 0.002, digits=3)}]\n"
    f"    l_6: [{values(1000, 0.0003)}]\n"
    f"    theta_c: [{values(1000, 0.00628, -3.14, digits=5)}]\n"
    "repetitions: 1\n"
)


@pytest.fixture
def no_expansion(monkeypatch):
    """Every way of expanding a grid or planning its trials fails the test if called."""

    def forbidden(*args, **kwargs):
        raise AssertionError("a grid over the cap was expanded")

    monkeypatch.setattr(rc, "expand_grid", forbidden)
    monkeypatch.setattr(rig.protocol.schema, "check_conditions", forbidden)
    monkeypatch.setattr(rc.itertools, "product", forbidden)
    monkeypatch.setattr(rig.plan, "plan_trials", forbidden)
    monkeypatch.setattr(rig.plan, "block_order", forbidden)


def test_a_1000_cubed_grid_is_refused_without_expanding_it(validate, no_expansion):
    assert rejected(validate, GRID_1000_CUBED) == [
        "p.yaml:5: conditions.grid: 1000 x 1000 x 1000 = 1000000000 conditions; at most 1000"
    ]


def test_a_grid_within_the_cap_is_expanded_by_expand_grid(validate, monkeypatch):
    """The counterpart of the test above: expand_grid is the expansion, so forbidding it
    there means something."""
    calls = []
    real = rc.expand_grid
    monkeypatch.setattr(rc, "expand_grid", lambda axes: calls.append(axes) or real(axes))
    accepted(validate, BASE)
    assert len(calls) == 1


# --- a trial always ends -------------------------------------------------------------------


def test_max_steps_null_is_the_default_cap(validate):
    accepted(validate, BASE + "success: {max_steps: null}\n")
    assert load_protocol("p.yaml").success.max_steps == MAX_STEPS


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_protocol_has_a_bounded_walk(path):
    s = load_protocol(path).success
    assert s.max_steps is not None and s.max_walk_s <= MAX_WALK_S


def test_a_walker_that_steps_in_place_ends_at_max_steps_within_max_walk_s(validate):
    """The monitor ends a walk that never advances and never times out (each strike just
    inside step_timeout_s) at max_steps: by max_walk_s at the latest."""
    accepted(validate, BASE + "success: {step_timeout_s: 10, track_length_m: 1}\n")
    p = load_protocol("p.yaml")
    s = p.success
    assert (s.max_steps, s.max_walk_s) == (MAX_STEPS, MAX_WALK_S)
    mon = TrialMonitor(p.params_for(p.conditions[0]), s)
    t = 0.0
    mon.launch(t)
    for k in range(s.max_steps):
        assert mon.check(t) is None
        t += s.step_timeout_s * 0.999
        assert mon.check(t) is None, f"ended early, before strike {k + 1}"
        mon.on_strike(2 - k % 2, t, t, t, k % 256)  # no state: the walker does not advance
    assert mon.distance_m == 0.0
    end = mon.check(t)
    assert end is not None and end.reason == "max_steps" and t <= s.max_walk_s


def test_a_stalled_walker_ends_at_the_step_timeout(validate):
    accepted(validate, BASE + "success: {step_timeout_s: 10}\n")
    p = load_protocol("p.yaml")
    mon = TrialMonitor(p.params_for(p.conditions[0]), p.success)
    mon.launch(0.0)
    assert mon.check(10.0) is None
    end = mon.check(10.001)
    assert end is not None and end.reason == "step_timeout"


# --- files that are not protocols: one line each, never a traceback ----------------------

NESTED = "description: " + "[" * 500 + "]" * 500 + "\n"
LAUGHS = "".join(
    f"l{j}: &l{j} [" + ", ".join([f"*l{j - 1}"] * 9 if j else ["lol"] * 9) + "]\n"
    for j in range(10)
)
MERGES = "".join(
    f"m{j}: &m{j} {{"
    + (f"<<: [{', '.join([f'*m{j - 1}'] * 9)}], x{j}: 1" if j else "a: 1, b: 2, c: 3")
    + "}\n"
    for j in range(10)
)


@pytest.mark.parametrize(
    "content, expected",
    [
        (b"name: t\n\x00robot: x\n", ["p.yaml:2: not a text file: a NUL byte (YAML allows none)"]),
        (NESTED, ["p.yaml:1: YAML refused: nested deeper than 32 levels"]),
        ("name: t\n\trobot: {preset: model2}\n",
         ["p.yaml:2: YAML syntax error: found character '\\t' that cannot start any token"]),
        (BASE + "name: u\n", ["p.yaml:6: name: duplicate key (first on line 1)"]),
        (b"\x7fELF\x02\x01\x01\x00" + bytes(200),
         ["p.yaml:1: not a text file: control character #x007f (YAML allows none)"]),
        (bytes(range(256)) * 8, ["p.yaml:2: not a UTF-8 text file (byte 0x80)"]),
        (b"name: t\n" + "description: café\n".encode("latin-1"),
         ["p.yaml:2: not a UTF-8 text file (byte 0xe9)"]),
        (b"", ["p.yaml: the file is empty"]),
        ("# only a comment\n", ["p.yaml: the file is empty"]),
        (LAUGHS, ["p.yaml:4: YAML refused: aliases expand this to more than 60000 nodes"]),
        (MERGES, ["p.yaml:5: YAML refused: aliases expand this to more than 60000 nodes"]),
        ("a: &a [1, *a]\n", ["p.yaml:1: YAML refused: an alias names a node that contains it"]),
        ("robot: *nowhere\n", ["p.yaml:1: YAML syntax error: found undefined alias 'nowhere'"]),
        (BASE + "seed: " + "9" * 5000 + "\n",
         ["p.yaml:6: seed: cannot read this value: an integer of 5000 digits"]),
        (BASE.replace("l_6: [0.10, 0.17]", "l_6: [" + "9" * 400 + "]"),
         ["p.yaml:4: conditions.grid.l_6[0]: " + "9" * 40 + "... (400 characters) is not a "
          "finite number"]),
        (BASE + "description: 2001-13-45\n",
         ["p.yaml:6: description: cannot read this value: month must be in 1..12"]),
        (BASE + "description: !!binary AAAA\n",
         ["p.yaml:6: description: expected a string, got b'\\x00\\x00\\x00'"]),
        (BASE + "description: !!python/object:os.system x\n",
         ["p.yaml:6: description: cannot read this value: could not determine a constructor "
          "for the tag 'tag:yaml.org,2002:python/object:os.system'"]),
        (BASE + '"a\\nb": 1\n', ["p.yaml:6: a\\nb: unknown key; valid keys: name, description, "
                                 "robot, controller, success, conditions, repetitions, order, "
                                 "seed, retry_aborted, launch, model, virtual, faults, "
                                 "compare, report"]),
    ],
    ids=["nul", "nested-500", "tab", "duplicate-key", "elf", "binary", "latin-1", "empty",
         "comment-only", "billion-laughs", "merge-laughs", "recursive-alias", "undefined-alias",
         "5000-digit-int", "400-digit-float", "bad-date", "binary-tag", "python-tag",
         "newline-in-key"],
)  # fmt: skip
def test_bad_yaml_is_one_line_never_a_traceback(validate, content, expected):
    assert rejected(validate, content) == expected


def test_a_utf8_bom_is_fine(validate):
    accepted(validate, b"\xef\xbb\xbf" + BASE.encode())


def test_a_directory(validate):
    Path("p.yaml").mkdir()
    assert rejected(validate, None) == ["p.yaml: is a directory, not a protocol file"]


def test_a_missing_file(validate):
    assert rejected(validate, None) == ["p.yaml: no such file"]


def test_an_unreadable_file(validate, monkeypatch):
    Path("p.yaml").write_text(BASE)
    Path("p.yaml").chmod(0)
    if os.geteuid() == 0:  # root reads it anyway: the OS's refusal, simulated
        real = Path.open

        def refuse(self, *args, **kwargs):
            if self.name == "p.yaml":
                raise PermissionError(13, "Permission denied", str(self))
            return real(self, *args, **kwargs)

        monkeypatch.setattr(Path, "open", refuse)
    try:
        assert rejected(validate, None) == ["p.yaml: cannot read: permission denied"]
    finally:
        Path("p.yaml").chmod(0o644)


def test_a_huge_file_is_not_read_past_the_cap(validate, monkeypatch):
    with Path("p.yaml").open("wb") as f:  # 1 GiB, sparse
        f.write(BASE.encode())
        f.truncate(1 << 30)
    asked = []
    real = Path.open

    class Spy:
        def __init__(self, f):
            self.f = f

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

        def read(self, n=-1):
            asked.append(n)
            return self.f.read(n)

    def spy(self, *args, **kwargs):
        f = real(self, *args, **kwargs)
        return Spy(f) if self.name == "p.yaml" else f

    monkeypatch.setattr(Path, "open", spy)
    assert rejected(validate, None) == ["p.yaml: larger than 1 MiB: not a protocol file"]
    assert asked == [MAX_FILE_BYTES + 1]  # one read, of the cap and a byte: no more


def test_the_file_size_cap_edge(validate, monkeypatch):
    monkeypatch.setattr(rig.yamlcheck, "MAX_FILE_BYTES", 1000)
    padded = BASE + "#" * (1000 - len(BASE) - 1) + "\n"
    assert len(padded.encode()) == 1000
    accepted(validate, padded)
    assert rejected(validate, padded + "\n") == [
        "p.yaml: larger than 1000 bytes: not a protocol file"
    ]


def test_the_depth_cap_edge(validate):
    inside = "description: " + "[" * (MAX_YAML_DEPTH - 1) + "]" * (MAX_YAML_DEPTH - 1) + "\n"
    # composed (the mapping is level 1), then refused as what it is: not a string
    assert rejected(validate, BASE + inside) == [
        "p.yaml:6: description: expected a string, got a list"
    ]
    outside = inside.replace("[", "[[", 1).replace("]", "]]", 1)
    assert rejected(validate, BASE + outside) == [
        f"p.yaml:6: YAML refused: nested deeper than {MAX_YAML_DEPTH} levels"
    ]


def test_aliases_count_toward_the_depth(validate):
    """Each line nests the one before one level deeper. The alias in a30's list is 2 levels
    under the top mapping and names a29, 31 levels high: the first too deep, reported at
    the line of the node it names (a29's, 30)."""
    chain = "a0: &a0 [x]\n" + "".join(f"a{j}: &a{j} [*a{j - 1}]\n" for j in range(1, 40))
    assert rejected(validate, chain) == [
        f"p.yaml:30: YAML refused: aliases nest this deeper than {MAX_YAML_DEPTH} levels"
    ]


def test_the_node_cap_edge(validate, monkeypatch):
    monkeypatch.setattr(rig.yamlcheck, "MAX_YAML_NODES", 500)
    # BASE: the top mapping, 4 keys and 4 values; robot's key and value; conditions' grid
    # key and value (a mapping), its l_6 key and list, the list's 2 values
    n_base = 1 + 8 + 2 + 2 + 2 + 2

    def text(n_nodes):  # description: [0, 0, ...]: a key, a list, its items
        return BASE + "description: [" + ", ".join(["0"] * (n_nodes - n_base - 2)) + "]\n"

    assert rejected(validate, text(500)) == ["p.yaml:6: description: expected a string, got a list"]
    assert rejected(validate, text(501)) == ["p.yaml:6: YAML refused: more than 500 nodes"]


def test_the_largest_resolved_protocol_fits_the_yaml_caps():
    """Every valid protocol's resolved form (session.yaml) is itself a valid file: 1000
    conditions, each a label and every parameter but the step timeout, fit the node cap."""
    per_condition = 1 + 2 * (1 + len(FIELDS) - 1)  # the mapping, then key and value each
    rest = 400  # every other section, resolved
    assert MAX_CONDITIONS * per_condition + rest <= MAX_YAML_NODES


def test_problems_are_capped_with_a_count_of_the_rest(validate):
    many = BASE + "".join(f"bogus{i}: 1\n" for i in range(300))
    got = rejected(validate, many)
    assert len(got) == MAX_PROBLEMS + 1
    assert got[-1] == "p.yaml: 200 more problems not shown"
    assert got[0].startswith("p.yaml:6: bogus0: unknown key; valid keys: name, ")
    assert got[99].startswith("p.yaml:105: bogus99: unknown key")


def test_parse_protocol_refuses_huge_text():
    with pytest.raises(rp.ProtocolError) as e:
        rp.parse_protocol("#" * (MAX_FILE_BYTES + 1), "<big>")
    assert str(e.value) == "<big>: larger than 1 MiB: not a protocol"


# --- the session directory ----------------------------------------------------------------


def test_session_id_cuts_a_long_name():
    sid = session_id("x" * 10_000, when=0)
    assert sid == "19700101-000000-" + "x" * 60
    assert session_id("a" * 59 + "-.-b", when=0) == "19700101-000000-" + "a" * 59
    assert session_id("ü" * 1000, when=0) == "19700101-000000"


def test_a_session_directory_for_a_10000_character_name(tmp_path):
    d = new_session_dir(tmp_path, "n" * 10_000)
    assert d.is_dir() and (d / "trials").is_dir()
    assert len(d.name) <= 16 + 60


def test_a_session_directory_that_cannot_be_created_is_one_line(tmp_path):
    (tmp_path / "logs").write_text("a file, not a directory")
    with pytest.raises(SessionError) as e:
        new_session_dir(tmp_path / "logs", "demo")
    assert str(e.value).startswith(f"cannot create a session directory in {tmp_path / 'logs'}")
    assert "\n" not in str(e.value)


# --- protocols/README.md states every cap ------------------------------------------------


def test_readme_states_every_cap_and_range():
    readme = (ROOT / "protocols" / "README.md").read_text()
    rows = {line.split("|")[1].strip(): line for line in readme.splitlines() if "|" in line}
    for name in ("MAX_TRIALS", "MAX_CONDITIONS", "MAX_REPETITIONS", "MAX_STEPS", "MAX_WALK_S",
                 "MAX_TRACK_M", "MAX_MODEL_TRIALS", "MAX_RETRIES", "SEED_LIMIT", "MAX_NAME_CHARS",
                 "MAX_FILE_BYTES", "MAX_YAML_DEPTH", "MAX_YAML_NODES", "MAX_PROBLEMS",
                 "MAX_BOUNCES", "MAX_FAULT_DELAY_S", "STEP_TIMEOUT_MIN_S",
                 "STEP_TIMEOUT_MAX_S"):  # fmt: skip
        assert any(f"`{name}`" in k for k in rows), name
    for section, limits in (("virtual", REALISM_LIMITS), ("faults", FAULT_LIMITS)):
        for key, lim in limits.items():
            assert f"| `{key}` | {lim.describe()} | {lim.why} |" in readme, (section, key)
    caps = {
        "MAX_TRIALS": "10,000", "MAX_CONDITIONS": "1000", "MAX_REPETITIONS": "1000",
        "MAX_STEPS": "1000", "MAX_WALK_S": "10,000 s", "MAX_TRACK_M": "100 m",
        "MAX_MODEL_TRIALS": "1,000,000", "MAX_RETRIES": "10", "SEED_LIMIT": "2^63 - 1",
        "MAX_NAME_CHARS": "100 characters", "MAX_FILE_BYTES": "1 MiB",
        "MAX_YAML_DEPTH": "32 levels", "MAX_YAML_NODES": "60,000", "MAX_PROBLEMS": "100",
        "MAX_BOUNCES": "100", "MAX_FAULT_DELAY_S": "1 s",
    }  # fmt: skip
    values = {
        "MAX_TRIALS": 10_000, "MAX_CONDITIONS": 1000, "MAX_REPETITIONS": 1000, "MAX_STEPS": 1000,
        "MAX_WALK_S": 10_000, "MAX_TRACK_M": 100, "MAX_MODEL_TRIALS": 1_000_000,
        "MAX_RETRIES": 10, "SEED_LIMIT": 2**63, "MAX_NAME_CHARS": 100,
        "MAX_FILE_BYTES": 1 << 20, "MAX_YAML_DEPTH": 32, "MAX_YAML_NODES": 60_000,
        "MAX_PROBLEMS": 100,
    }  # fmt: skip
    import sim_model.params

    for name, value in values.items():
        owner = next(m for m in (rp.data, rig.yamlcheck, sim_model.params) if hasattr(m, name))
        assert getattr(owner, name) == value, name
    import drivers.virtual.faults as vf

    assert (vf.MAX_BOUNCES, vf.MAX_FAULT_DELAY_S) == (100, 1.0)
    for name, shown in caps.items():
        row = next(line for k, line in rows.items() if f"`{name}`" in k)
        assert shown in row, (name, row)


def test_yaml_safe_dump_of_a_resolved_protocol_stays_loadable(tmp_path):
    """A resolved protocol (session.yaml) read back as a file passes every cap."""
    p = load_protocol(ROOT / "protocols" / "cw_length_sweep.yaml")
    d = p.resolved()
    del d["source"]
    path = tmp_path / "r.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    q = load_protocol(path)
    assert dataclasses.replace(q, source=p.source) == p
