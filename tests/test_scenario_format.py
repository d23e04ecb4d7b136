"""The scenario file format: the resolved-TOML writer and its documentation.

* :func:`scenarios.toml_out.scenario_to_toml` round-trips every built-in scenario and
  hypothesis-generated values (floats at full precision, escaped strings, absent
  optional keys read back as None), and its files pass ``load_scenario``.
* ``docs/scenario-format.md``'s reference table names exactly the schema's leaf keys,
  with the schema's types and defaults, so the document cannot drift from the code.
* ``examples/annotated_scenario.toml`` is the document's example, has every table and a
  comment on every key, loads, and runs through the installed ``l1wbc`` CLI.
"""

from __future__ import annotations

import dataclasses
import math
import re
import shutil
import subprocess
import sys
import tomllib
import types
import typing
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scenarios import files, validation
from scenarios.build import load_scenario
from scenarios.config import L1Config, RobotConfig, Scenario
from scenarios.files import builtin_names, read_scenario
from scenarios.schema import from_dict
from scenarios.toml_out import scenario_to_toml
from tests.schema_helpers import schema_leaves

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "scenario-format.md"
EXAMPLE = ROOT / "examples" / "annotated_scenario.toml"


# --- the schema, walked ------------------------------------------------------------------


def schema_tables(cls: type = Scenario, prefix: str = "") -> list[str]:
    """Dotted names of every sub-table of the schema (``plant``, ``controller.l1``, ...)."""
    tables = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(hints[f.name]):
            tables.append(f"{prefix}{f.name}")
            tables += schema_tables(hints[f.name], f"{prefix}{f.name}.")
    return tables


_TYPE_NAMES = {float: "float", int: "integer", str: "string", bool: "bool"}


def _type_name(hint: Any) -> str:
    """How the reference table names a schema type (``list of floats``, ...)."""
    if typing.get_origin(hint) is dict:  # a table of values by name
        return f"table of {_type_name(typing.get_args(hint)[1])}s"
    if dataclasses.is_dataclass(hint):  # an entry of a list of tables
        return "table"
    if typing.get_origin(hint) in (typing.Union, types.UnionType):  # float | str
        return " or ".join(_type_name(a) for a in typing.get_args(hint) if a is not type(None))
    if typing.get_origin(hint) is list:
        (item,) = typing.get_args(hint)
        inner = _type_name(item)
        plural = inner.replace("list of ", "lists of ") if inner.startswith("list") else (
            inner + "s")
        return f"list of {plural}"
    return _TYPE_NAMES[hint]


# --- the reference table, parsed ---------------------------------------------------------

_CODE = re.compile(r"^`([^`]*)`$")


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def reference_rows(text: str | None = None) -> dict[str, dict[str, str]]:
    """Dotted key -> {column: cell} of every row of the doc's ``| key | ...`` tables."""
    lines = (DOC.read_text() if text is None else text).splitlines()
    rows: dict[str, dict[str, str]] = {}
    header: list[str] | None = None
    for line in lines:
        if not line.startswith("|"):
            header = None
            continue
        cells = _cells(line)
        if cells[0] == "key":
            header = cells
            continue
        if header is None or set("".join(cells)) <= set("-: "):
            continue
        assert len(cells) == len(header), f"malformed row (a '|' in a cell?): {line}"
        match = _CODE.match(cells[0])
        assert match, f"the key cell must be `dotted.key`: {line}"
        key = match.group(1)
        assert key not in rows, f"{key} is in the reference twice"
        rows[key] = dict(zip(header, cells, strict=True))
    return rows


def _parse_default(cell: str) -> Any:
    """The default column: ``absent`` (None) or one backticked TOML value."""
    if cell == "absent":
        return None
    match = _CODE.match(cell)
    assert match, f"default cell {cell!r} must be 'absent' or one `TOML value`"
    return tomllib.loads(f"v = {match.group(1)}")["v"]


# --- (a) the round trip ------------------------------------------------------------------


def _round_trip(s: Scenario) -> Scenario:
    return from_dict(Scenario, tomllib.loads(scenario_to_toml(s)))


@pytest.mark.parametrize("name", builtin_names())
def test_builtin_scenarios_round_trip(name: str, tmp_path: Path) -> None:
    s = read_scenario(name)
    text = scenario_to_toml(s)
    assert from_dict(Scenario, tomllib.loads(text)) == s
    # The file is a scenario l1wbc run accepts: load_scenario adds the robot checks.
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    assert load_scenario(str(path)) == s


def test_every_key_is_written_and_none_is_omitted() -> None:
    s = read_scenario("paper-fig4")
    assert s.controller.kpd is None and s.controller.l1.filter_bandwidth is None
    raw = tomllib.loads(scenario_to_toml(s))
    assert "kpd" not in raw["controller"]
    assert "filter_bandwidth" not in raw["controller"]["l1"]
    assert "effort_limit" not in raw["plant"] and raw["robot"] == {"kind": "planar_arm"}
    back = from_dict(Scenario, raw)
    assert back.controller.kpd is None and back.controller.l1.filter_bandwidth is None
    assert back.plant.effort_limit is None and back.robot.preset is None
    for key in schema_leaves():  # every key is written unless its value is None
        node: Any = raw
        parts = key.split(".")
        for part in parts[:-1]:
            node = node[part]
        assert (parts[-1] in node) == (_value_of(s, key) is not None), key


def _value_of(s: Scenario, key: str) -> Any:
    node: Any = s
    for part in key.split("."):
        node = getattr(node, part)
    return node


def test_optional_keys_and_urdf_table_round_trip() -> None:
    s = read_scenario("paper-limits")
    robot = RobotConfig(kind="urdf", preset="z1-rail", urdf="a/b.urdf", srdf="a/b.srdf",
                        keyframe="home", root_joint="fixed", tool_frame="tool0",
                        tool_offset=[0.1, -0.0, 1e-17], contact_frames=[],
                        locked_joints=["j1", "j 2"], task_axes=["x", "z"])
    s = replace(s, robot=robot, controller=replace(
        s.controller, kpd=[[1000.0, 100.0, 0.0, 0.0], [0.0, 0.0, 1e3, 1e2]],
        l1=replace(s.controller.l1, filter_bandwidth=123.456)))
    assert _round_trip(s) == s


def test_non_finite_floats_and_bad_values() -> None:
    s = replace(read_scenario("paper-fig4"), duration=math.inf)
    assert _round_trip(s).duration == math.inf
    nan = _round_trip(replace(s, duration=math.nan)).duration
    assert math.isnan(nan)
    with pytest.raises(ValueError, match="description is None"):
        scenario_to_toml(replace(s, description=None))  # type: ignore[arg-type]


_finite = st.floats(allow_nan=False, allow_infinity=False)
_int64 = st.integers(min_value=-(2**63), max_value=2**63 - 1)


@settings(max_examples=150, deadline=None)
@given(object_mass=_finite, duration=_finite, delta=st.lists(_finite, max_size=4),
       a_m=st.lists(st.lists(_finite, min_size=2, max_size=2), min_size=2, max_size=2),
       bandwidth=st.none() | _finite, seed=_int64, eta2m=st.booleans(),
       description=st.text(), controllers=st.lists(st.text(), max_size=3))
def test_generated_values_round_trip(object_mass: float, duration: float, delta: list[float],
                                     a_m: list[list[float]], bandwidth: float | None,
                                     seed: int, eta2m: bool, description: str,
                                     controllers: list[str]) -> None:
    base = read_scenario("paper-fig4")
    s = replace(
        base, description=description, controllers=controllers, duration=duration,
        plant=replace(base.plant, object_mass=object_mass),
        command=replace(base.command, delta=delta),
        noise=replace(base.noise, seed=seed),
        controller=replace(base.controller, l1=L1Config(
            a_m_block=a_m, filter_bandwidth=bandwidth, eta2m=eta2m)))
    back = _round_trip(s)
    assert back == s
    # == treats 0.0 and -0.0 as equal; the bits must survive too
    assert math.copysign(1.0, back.duration) == math.copysign(1.0, duration)


# --- (b), (c) the reference table against the schema ---------------------------------------


def test_reference_names_exactly_the_schema_keys() -> None:
    documented, schema = set(reference_rows()), set(schema_leaves())
    assert not schema - documented, f"keys missing from {DOC.name}: {sorted(schema - documented)}"
    assert not documented - schema, f"keys in {DOC.name} unknown to the schema: " \
                                    f"{sorted(documented - schema)}"


def test_reference_types_and_defaults_match_the_schema() -> None:
    rows = reference_rows()
    for key, (hint, default) in schema_leaves().items():
        row = rows[key]
        assert row["type"] == _type_name(hint), key
        quoted = _parse_default(row["default"])
        assert quoted == default, f"{key}: doc says {row['default']}, schema {default!r}"
        assert type(quoted) is type(default), f"{key}: {row['default']} is not {hint}"


def test_reference_quotes_the_validated_bounds() -> None:
    """Every closed range of ``scenarios.validation.BOUNDS`` is quoted in its key's row."""
    rows = reference_rows()
    bounds = validation.BOUNDS
    for key, (low, high) in bounds.items():
        allowed = rows[key]["allowed"]
        for end in (low, high):
            assert f"{end:g}" in allowed, f"{key}: bound {end:g} is not in '{allowed}'"
    assert f"1 to {validation.MAX_SUBSTEPS}" in rows["plant.substeps"]["allowed"]


def test_reference_parser_catches_drift() -> None:
    text = ("| key | type | unit | default | allowed | applies to | meaning |\n"
            "|---|---|---|---|---|---|---|\n"
            "| `plant.object_mas` | float | kg | `5.0` | > 0 | all | typo |\n")
    assert set(reference_rows(text)) - set(schema_leaves()) == {"plant.object_mas"}
    with pytest.raises(AssertionError):
        _parse_default("5 kg")


# --- what the document says the reader does ---------------------------------------------


def test_unnamed_file_is_named_after_its_stem(tmp_path: Path) -> None:
    path = tmp_path / "my_test.toml"
    path.write_text("duration = 5\n")
    assert read_scenario(str(path)).name == "my_test"


def test_relative_plugin_file_resolves_against_the_scenario_folder(tmp_path: Path) -> None:
    path = tmp_path / "with_plugin.toml"
    path.write_text('controllers = ["pd", "l1pd@my_alloc.py:Mine"]\n'
                    '[controller]\nallocator = "my_alloc.py:Mine"\n')
    s = read_scenario(str(path))
    expected = f"{tmp_path.resolve() / 'my_alloc.py'}:Mine"
    assert s.controller.allocator == expected
    assert s.controllers == ["pd", f"l1pd@{expected}"]
    assert _round_trip(s) == s


@pytest.mark.parametrize(("assignment", "value"), [
    ("plant.object_mass=10", 10), ("command.delta=[0.2,0.1]", [0.2, 0.1]),
    ("controller.l1.eta2m=false", False),
    ('controllers=["pd", "l1pd@qp_force"]', ["pd", "l1pd@qp_force"]),
    ("controller.l1.filter=second_order", "second_order"),
    ("controller.allocator=qp_force", "qp_force"), ("robot.preset=z1-rail", "z1-rail"),
    ('robot.urdf="my/robot.urdf"', "my/robot.urdf"),
])
def test_set_examples_of_the_document(assignment: str, value: Any) -> None:
    assert files.parse_override(assignment) == (assignment.partition("=")[0], value)


# --- (d) the annotated example ------------------------------------------------------------


def test_doc_shows_the_example_file_verbatim() -> None:
    blocks = re.findall(r"```toml\n(.*?)```", DOC.read_text(), flags=re.S)
    assert EXAMPLE.read_text() in blocks


def test_example_has_every_table_and_a_comment_on_every_key() -> None:
    raw = tomllib.loads(EXAMPLE.read_text())
    for table in schema_tables():
        node: Any = raw
        for part in table.split("."):
            assert part in node, f"[{table}] is missing from {EXAMPLE.name}"
            node = node[part]
    for line in EXAMPLE.read_text().splitlines():
        stripped = line.strip()
        if stripped and not stripped.startswith(("#", "[")):
            assert re.search(r"\s#\s", stripped), f"key without a comment: {line}"


def test_example_loads_from_the_repo_root(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    s = load_scenario("examples/annotated_scenario.toml")
    assert s.robot.kind == "planar_arm" and s.name == "annotated-example"
    assert _round_trip(s) == s


def _l1wbc() -> str:
    found = Path(sys.executable).parent / "l1wbc"
    return str(found) if found.exists() else (shutil.which("l1wbc") or "")


def test_example_runs_through_the_installed_cli(tmp_path: Path) -> None:
    cli = _l1wbc()
    if not cli:
        pytest.skip("the l1wbc console script is not installed")
    result = subprocess.run([cli, "run", str(EXAMPLE), "--set", "duration=0.2"],
                            cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    out = tmp_path / "results" / "annotated-example"
    assert (out / "metrics.json").is_file()
    resolved = out / "scenario.toml"
    if resolved.is_file():  # once scenarios/report.py writes it with every run
        assert load_scenario(str(resolved)) == load_scenario(str(EXAMPLE), ["duration=0.2"])
