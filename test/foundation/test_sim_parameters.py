"""One simulator parameter table: ``sim/config.py`` and the gen3_driver entries of the contract agree.

The simulator's parameters are defined once in the field metadata of
:mod:`kinova_safe_compliance.sim.config` (listed by :func:`~kinova_safe_compliance.sim.parameter_specs`)
and declared to ROS from ``msg_conventions/interfaces.yaml`` (the gen3_driver node). These tests hold
the two equal both ways: every simulator key is declared with its type, default, range, unit, size
and description, read-only; and every declared parameter in the simulator's namespace (a top-level
field or a section of :class:`~kinova_safe_compliance.sim.SimConfig`) is a simulator key. The
driver's own parameters (clock and spin modes, the lockstep gate, the F/T box, ...) live outside
that namespace and are the node's alone.
"""

from __future__ import annotations

import dataclasses

import pytest

from kinova_safe_compliance.contract import load_contract
from kinova_safe_compliance.sim import SimConfig, parameter_specs

SPECS = {spec.key: spec for spec in parameter_specs()}
DECLARED = load_contract().parameters("gen3_driver")
FIELDS = {f.name for f in dataclasses.fields(SimConfig)}  # top-level fields and sections


def _in_sim_namespace(name: str) -> bool:
    """Whether ``name`` claims a simulator field or section (``seed``, ``friction.*``)."""
    return name.partition(".")[0] in FIELDS


def _plain(value):
    """Tuples as lists (the contract's YAML gives lists)."""
    return list(value) if isinstance(value, tuple) else value


def test_the_table_is_not_empty():
    assert len(SPECS) > 30 and {"reality_gap", "seed", "friction.coulomb_large"} <= set(SPECS)


@pytest.mark.parametrize("key", list(SPECS))
def test_every_simulator_key_is_declared_the_same(key):
    spec, declared = SPECS[key], DECLARED.get(key)
    assert declared is not None, f"{key} is a simulator parameter (sim/config.py) the contract does not declare"
    ours = (spec.type, _plain(spec.default), None if spec.lo is None and spec.hi is None else (spec.lo, spec.hi),
            spec.unit, spec.size, spec.description)
    theirs = (declared.type, _plain(declared.default), declared.range, declared.unit, declared.size,
              declared.description)
    names = ("type", "default", "range", "unit", "size", "description")
    assert {n: (a, b) for n, a, b in zip(names, ours, theirs) if a != b or type(a) is not type(b)} == {}, key
    assert declared.read_only and declared.choices is None, f"{key}: the model is built once at start-up"
    assert declared.check(_plain(spec.default)) is None


def test_every_declared_parameter_in_the_simulators_namespace_is_a_simulator_key():
    in_namespace = {name for name in DECLARED if _in_sim_namespace(name)}
    assert in_namespace - set(SPECS) == set(), "declared in the contract, unknown to sim/config.py"
    assert set(SPECS) <= in_namespace  # and the namespace rule covers the whole table


def test_the_namespace_rule():
    assert _in_sim_namespace("seed") and _in_sim_namespace("friction.coulomb_large")
    assert _in_sim_namespace("friction") and _in_sim_namespace("friction.typo")  # then not in SPECS: a failure
    assert not _in_sim_namespace("ft_box.port") and not _in_sim_namespace("clock_mode")
