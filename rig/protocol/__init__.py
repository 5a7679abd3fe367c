"""Trial protocols: the YAML schema, its validation, and the resolved form.

A protocol file says which robot, controller and success criterion a session
uses, which counterweight conditions it compares, how often and in what order.
``load_protocol`` reads one and checks everything before anything runs: types,
units, the robot's mechanical limits (the paper's Table IV), that every
condition gives a buildable ``WalkerParams``. It collects *all* problems, each
one line ``file:line: key.path[i]: message``, so the operator fixes a file in
one go. ``Protocol.resolved()`` is the same protocol with every default filled
in, as plain data for ``session.yaml``; ``protocol_from_resolved`` rebuilds it
exactly (``rig run --resume``). The resolved form is itself a valid protocol
(conditions written as a ``list``), so both paths share one validator.

The package: ``data`` (the resolved protocol and its caps), ``schema`` (YAML to a
validated protocol) and ``conditions`` (the walker's parameters and the conditions made
of them).
"""

from rig.protocol.data import (
    MAX_CONDITIONS,
    MAX_STEPS,
    MAX_TRIALS,
    MAX_WALK_S,
    Condition,
    Controller,
    Protocol,
    ProtocolError,
    SuccessCriterion,
)
from rig.protocol.schema import load_protocol, parse_protocol, protocol_from_resolved
from rig.yamlcheck import Problem
from sim_model.params import FIELDS

__all__ = [
    "FIELDS",
    "MAX_CONDITIONS",
    "MAX_STEPS",
    "MAX_TRIALS",
    "MAX_WALK_S",
    "Condition",
    "Controller",
    "Problem",
    "Protocol",
    "ProtocolError",
    "SuccessCriterion",
    "load_protocol",
    "parse_protocol",
    "protocol_from_resolved",
]
