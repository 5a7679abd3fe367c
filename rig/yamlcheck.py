"""A checker for YAML files that people write by hand: every problem, one line each.

Domain-free: it knows YAML, numbers, ranges, units and keys, nothing of walkers. A file
is read within caps (``read_text``: size, UTF-8; ``compose``: nesting, node count with
aliases expanded, control characters), then walked by a ``Reader`` that converts
values against ``Spec``s and records a ``Problem`` (``file:line: key.path: message``)
for each thing wrong, so the writer fixes a file in one go. ``rig.protocol`` is the
schema built on it.
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from rig.errors import EXIT_USAGE, RigError

#: The file itself: read at most this much (a protocol is a few kB; its largest possible
#: resolved form, 1000 conditions setting every parameter, about 0.5 MB).
MAX_FILE_BYTES = 1 << 20
#: YAML nesting (a protocol needs 5 levels): PyYAML's composer recurses per level.
MAX_YAML_DEPTH = 32
#: YAML nodes, with every alias counted as a copy of what it names ("billion laughs"):
#: the largest protocol (1000 conditions, each setting every parameter) has ~53,000.
MAX_YAML_NODES = 60_000
#: Problems reported for one file (then one line says how many more).
MAX_PROBLEMS = 100


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a protocol, printed as one line an editor can jump to."""

    file: str
    line: int | None
    """1-based line of the offending YAML node; None when there is no line (missing file)."""
    path: str
    """Key path, ``conditions.grid.l_6[2]`` (list items 0-based); empty for the whole file."""
    message: str

    def __str__(self) -> str:
        where = self.file if self.line is None else f"{self.file}:{self.line}"
        text = f"{where}: {self.path}: {self.message}" if self.path else f"{where}: {self.message}"
        return _CONTROL.sub(lambda m: repr(m.group())[1:-1], text)  # one line, always


_CONTROL = re.compile(r"[\x00-\x1f\x7f\x85\u2028\u2029]")
"""Characters that would break a problem's line (a newline in a quoted key, a file name)."""


class ProblemsError(RigError):
    """A file that cannot be used; ``problems`` lists every reason, one line each.

    At most MAX_PROBLEMS are kept (in file order), then one line says how many more.
    """

    def __init__(self, problems: list[Problem]):
        ordered = sorted(problems, key=lambda p: p.line or 0)  # stable: file order
        if len(ordered) > MAX_PROBLEMS:
            more = len(ordered) - MAX_PROBLEMS
            ordered = [
                *ordered[:MAX_PROBLEMS],
                Problem(ordered[0].file, None, "", f"{more} more problems not shown"),
            ]
        self.problems = ordered
        super().__init__("\n".join(str(p) for p in self.problems), EXIT_USAGE)


@dataclass(frozen=True)
class Spec:
    """What one value may be: its kind, unit and range."""

    kind: str = "float"
    """``float`` (int accepted), ``int``, ``str`` (non-empty), ``text`` (any string), ``enum``."""
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    """The lower bound itself is not allowed (a period, a gain)."""
    allow_inf: bool = False
    choices: tuple[str, ...] = ()
    nullable: bool = False
    max_len: int | None = None
    """``str``, ``text``: at most this many characters."""


def read_text(path: str | Path, file: str) -> str:
    """The file's text: at most MAX_FILE_BYTES of UTF-8; a one-line ProblemsError if not."""

    def refuse(message: str, line: int | None = None) -> ProblemsError:
        return ProblemsError([Problem(file, line, "", message)])

    try:
        with Path(path).open("rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)  # never more: /dev/zero is a file too
    except FileNotFoundError:
        raise refuse("no such file") from None
    except IsADirectoryError:
        raise refuse("is a directory, not a protocol file") from None
    except PermissionError:
        raise refuse("cannot read: permission denied") from None
    except OSError as e:
        raise refuse(f"cannot read: {e.strerror or e}") from None
    except ValueError as e:  # a NUL in the name
        raise refuse(f"cannot read: {e}") from None
    if len(data) > MAX_FILE_BYTES:
        raise refuse(f"larger than {_size(MAX_FILE_BYTES)}: not a protocol file")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise refuse(f"not a UTF-8 text file (byte 0x{data[e.start]:02x})", line) from None


def _size(n: int) -> str:
    return f"{n >> 20} MiB" if n % (1 << 20) == 0 else f"{n} bytes"


class _RefusedError(Exception):
    """YAML this loader will not compose further (too deep, too many nodes)."""

    def __init__(self, mark: Any, message: str):
        super().__init__(message)
        self.line = mark.line + 1 if mark is not None else None
        self.message = message


class _BoundedLoader(yaml.SafeLoader):
    """SafeLoader that stops composing at MAX_YAML_DEPTH levels or MAX_YAML_NODES nodes,
    so a hostile file costs neither the stack (the composer recurses per level) nor memory."""

    def __init__(self, stream: str):
        super().__init__(stream)
        self._depth = 0
        self._nodes = 0

    def compose_node(self, parent: Node | None, index: Any) -> Node | None:
        self._nodes += 1
        if self._depth >= MAX_YAML_DEPTH:
            raise _RefusedError(
                self.peek_event().start_mark, f"nested deeper than {MAX_YAML_DEPTH} levels"
            )
        if self._nodes > MAX_YAML_NODES:
            raise _RefusedError(self.peek_event().start_mark, f"more than {MAX_YAML_NODES} nodes")
        self._depth += 1
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _check_expansion(root: Node) -> None:
    """_RefusedError if the tree, every alias counted as a copy of the node it names, is deeper
    than MAX_YAML_DEPTH or larger than MAX_YAML_NODES, or contains itself.

    Aliases share nodes, so a few lines can name 10^9 of them (each level a list of nine
    aliases of the one before): whatever walks the tree as a tree (merge keys, the
    reader) would never finish. Sizes are memoized per node: linear in the file.
    """
    sizes: dict[int, tuple[int, int]] = {}  # id -> (nodes, height)
    open_: set[int] = set()

    def visit(node: Node, depth: int) -> tuple[int, int]:
        key = id(node)
        if key in open_:
            raise _RefusedError(node.start_mark, "an alias names a node that contains it")
        if key not in sizes:
            open_.add(key)
            children: list[Node] = []
            if isinstance(node, SequenceNode):
                children = list(node.value)
            elif isinstance(node, MappingNode):
                children = [n for pair in node.value for n in pair]
            count, height = 1, 1
            for child in children:
                n, h = visit(child, depth + 1)
                count, height = count + n, max(height, h + 1)
                if count > MAX_YAML_NODES:
                    raise _RefusedError(
                        child.start_mark,
                        f"aliases expand this to more than {MAX_YAML_NODES} nodes",
                    )
            open_.discard(key)
            sizes[key] = (count, height)
        count, height = sizes[key]
        if depth + height > MAX_YAML_DEPTH:
            raise _RefusedError(
                node.start_mark, f"aliases nest this deeper than {MAX_YAML_DEPTH} levels"
            )
        return count, height

    visit(root, 0)


def compose(text: str, file: str) -> tuple[Node, yaml.SafeLoader]:
    """The YAML node tree of ``text`` (and the loader that constructs its values), within
    the caps; a one-line ProblemsError for anything that is not a YAML document."""

    def refuse(message: str, line: int | None = None) -> ProblemsError:
        return ProblemsError([Problem(file, line, "", message)])

    if len(text) > MAX_FILE_BYTES:
        raise refuse(f"larger than {_size(MAX_FILE_BYTES)}: not a protocol")
    try:
        loader = _BoundedLoader(text)
    except yaml.reader.ReaderError as e:  # a control character: checked before parsing
        line = text.count("\n", 0, e.position) + 1 if isinstance(e.position, int) else None
        what = "a NUL byte" if e.character == 0 else f"control character #x{e.character:04x}"
        raise refuse(f"not a text file: {what} (YAML allows none)", line) from None
    try:
        node = loader.get_single_node()
        if node is not None:
            _check_expansion(node)
    except _RefusedError as e:
        raise refuse(f"YAML refused: {e.message}", e.line) from None
    except RecursionError:  # the depth cap should come first; never a traceback
        raise refuse(f"YAML refused: nested deeper than {MAX_YAML_DEPTH} levels") from None
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        line = mark.line + 1 if mark else None
        what = e.problem or e.context or "unreadable"
        raise refuse(f"YAML syntax error: {what}", line) from None
    except yaml.YAMLError as e:
        raise refuse(f"YAML error: {' '.join(str(e).split())}") from None
    finally:
        loader.dispose()
    if node is None:
        raise refuse("the file is empty")
    return node, loader


BAD = object()
"""A value that failed its check (the problem is already recorded)."""
_NUMBER_TEXT = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)$")
"""``1e-3``: YAML 1.1 (PyYAML) reads exponents without a dot as strings; we take them."""


def fmt(v: Any) -> str:
    """A value as the user would type it."""
    if isinstance(v, float) and math.isfinite(v) and abs(abs(v) - math.pi) < 1e-15:
        return "-pi" if v < 0 else "pi"
    return repr(v) if isinstance(v, str) else str(v)


def _bound(v: float) -> str:
    """A range's end: ``0.0``, ``3.5``, ``pi``, ``1e+06`` (not ``1000000.0``)."""
    return f"{v:g}" if isinstance(v, float) and abs(v) >= 1e5 else fmt(v)


def clip(text: str, n: int = 40) -> str:
    """At most about n characters of something the user wrote (a 1 MB string is one line)."""
    return text if len(text) <= n else f"{text[:n]}... ({len(text)} characters)"


def describe_value(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f"the string {clip(repr(v))}"
    if isinstance(v, list):
        return "a list"
    if isinstance(v, dict):
        return "a mapping"
    return fmt(v)


class Reader:
    """Walks the YAML node tree, converting values and recording problems."""

    def __init__(self, file: str, loader: yaml.SafeLoader):
        self.file = file
        self.loader = loader
        self.problems: list[Problem] = []

    def problem(self, node: Node | None, path: str, message: str) -> None:
        mark = getattr(node, "start_mark", None)
        self.problems.append(Problem(self.file, mark.line + 1 if mark else None, path, message))

    # --- structure ---

    def plain(self, node: Node) -> Any:
        """A scalar's value; a list or mapping as an empty list or dict (for messages)."""
        if isinstance(node, SequenceNode):
            return []
        if isinstance(node, MappingNode):
            return {}
        try:
            return self.loader.construct_object(node, deep=True)
        except yaml.YAMLError as e:
            return _Unreadable(getattr(e, "problem", None) or str(e))
        except (ValueError, OverflowError) as e:  # a 5000-digit int, a 13th month
            if "integer string conversion" in str(e):
                return _Unreadable(f"an integer of {len(node.value)} digits")
            return _Unreadable(" ".join(str(e).split()))

    def mapping(
        self,
        node: Node,
        path: str,
        allowed: tuple[str, ...] | None,
        required: tuple[str, ...] = (),
        what: str = "",
        hint: str = "",
    ) -> dict[str, tuple[Node, Node]] | None:
        """Keys -> (key node, value node); unknown, duplicate and missing keys are problems.

        ``allowed`` None: any string key (the caller checks them).
        """
        if not isinstance(node, MappingNode):
            got = describe_value(self.plain(node))
            self.problem(node, path, f"expected a mapping{what}, got {got}")
            return None
        try:
            self.loader.flatten_mapping(node)
        except yaml.YAMLError as e:
            self.problem(node, path, f"bad merge key: {getattr(e, 'problem', e)}")
            return None
        out: dict[str, tuple[Node, Node]] = {}
        for k, v in node.value:
            key = self.plain(k)
            kpath = f"{path}.{clip(str(key))}" if path else clip(str(key))
            if not isinstance(key, str):
                self.problem(k, path or "(top)", f"keys must be names, got {describe_value(key)}")
                continue
            if key in out:
                line = out[key][0].start_mark.line + 1 if out[key][0].start_mark else "?"
                self.problem(k, kpath, f"duplicate key (first on line {line})")
                continue
            if allowed is not None and key not in allowed:
                self.problem(k, kpath, unknown_key(key, allowed, hint))
                continue
            out[key] = (k, v)
        for key in required:
            if key not in out:
                self.problem(node, path, f"missing required key {key!r}")
        return out

    def sequence(self, node: Node, path: str, what: str = "") -> list[Node] | None:
        if not isinstance(node, SequenceNode):
            self.problem(
                node, path, f"expected a list{what}, got {describe_value(self.plain(node))}"
            )
            return None
        return list(node.value)

    # --- values ---

    def value(self, node: Node, path: str, spec: Spec) -> Any:
        """The checked value of a scalar, or BAD."""
        v = self.plain(node)
        if isinstance(v, _Unreadable):
            self.problem(node, path, f"cannot read this value: {v.why}")
            return BAD
        if v is None and spec.nullable:
            return None
        if spec.kind in ("text", "str"):
            if not isinstance(v, str) or (spec.kind == "str" and not v.strip()):
                what = "a string" if spec.kind == "text" else "a non-empty string"
                self.problem(node, path, f"expected {what}, got {describe_value(v)}")
                return BAD
            if spec.max_len is not None and len(v) > spec.max_len:
                self.problem(node, path, f"{len(v)} characters; at most {spec.max_len}")
                return BAD
            return v
        if spec.kind == "enum":
            if not isinstance(v, str) or v not in spec.choices:
                got = repr(v) if isinstance(v, str) else describe_value(v)
                self.problem(node, path, f"{got} is not one of {', '.join(spec.choices)}")
                return BAD
            return v
        if isinstance(v, str) and _NUMBER_TEXT.match(v.strip()):
            v = float(v)
        written = node.value if isinstance(node, ScalarNode) else ""
        if (
            spec.kind == "int"
            and isinstance(v, float)
            and v.is_integer()
            and "e" in written.lower()
        ):
            v = int(v)  # 1e3: an integer, written with an exponent
        unit = f" {spec.unit}" if spec.unit else ""
        if spec.kind == "int":
            if isinstance(v, bool) or not isinstance(v, int):
                self.problem(node, path, f"expected an integer, got {describe_value(v)}")
                return BAD
        else:
            if isinstance(v, bool) or not isinstance(v, int | float):
                self.problem(
                    node, path, f"expected a number{' in' + unit}, got {describe_value(v)}"
                )
                return BAD
            try:
                v = float(v)
            except OverflowError:  # an integer of 400 digits
                self.problem(node, path, f"{clip(written)} is not a finite number")
                return BAD
            if math.isnan(v):
                self.problem(node, path, "nan is not a number")
                return BAD
            if math.isinf(v) and not spec.allow_inf:
                self.problem(node, path, f"{fmt(v)} is not a finite number")
                return BAD
            if v == math.inf:  # allowed: no limit, whatever the finite range
                return v
        shown = clip(written) if isinstance(node, ScalarNode) else fmt(v)  # as written
        if spec.lo is not None:
            if spec.lo_open and v <= spec.lo:
                self.problem(node, path, f"{shown} must be above {_bound(spec.lo)}{unit}")
                return BAD
            if v < spec.lo:
                self.problem(node, path, f"{shown} is below {_bound(spec.lo)}{unit}")
                return BAD
        if spec.hi is not None and v > spec.hi:
            self.problem(node, path, f"{shown} is above {_bound(spec.hi)}{unit}")
            return BAD
        return v

    def section(
        self, keys: dict[str, tuple[Node, Node]], specs: dict[str, Spec], path: str
    ) -> dict[str, Any]:
        """Check every present key of a flat section; returns the good values."""
        out = {}
        for key, (_, vnode) in keys.items():
            v = self.value(vnode, f"{path}.{key}", specs[key])
            if v is not BAD:
                out[key] = v
        return out


@dataclass(frozen=True)
class _Unreadable:
    why: str


def unknown_key(key: str, allowed: tuple[str, ...], hint: str = "") -> str:
    """Name the nearest valid key, else say what is valid."""
    near = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
    if near:
        return f"unknown key; did you mean {near[0]!r}?"
    return f"unknown key; valid keys: {hint or ', '.join(allowed)}"
