"""Plugin options with a schema (egosim.options): declarations, the JSON Schema, the one validator, aliases."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from egosim import registry
from egosim.errors import InputError
from egosim.options import option_problems, resolve_options
from egosim.plugin import Manifest, Option

DECLARED = Manifest(
    name="declared", version="1.0", runtime="egosim_no_such_runtime:Body",
    options=(
        Option("gain", 1.0, "how hard it pulls", unit="1", exclusive_minimum=0.0, maximum=5.0),
        Option("height_m", None, "null: placed from the data", unit="m", type="number", nullable=True,
               minimum=-10.0, maximum=10.0, aliases=("height",)),
        Option("size_width", 64, "pixels", unit="px", minimum=8, maximum=2048, aliases=("size",)),
        Option("size_height", 64, "pixels", unit="px", minimum=8, maximum=2048, aliases=("size",)),
        Option("cutoff_hz", "auto", "a cutoff, 0 = off, or auto", unit="Hz", type=("number", "string"),
               choices=("auto",), minimum=0.0),
        Option("look", "none", "where to look", choices=("none", "left")),
    ),
)


def test_a_manifest_with_defaults_only_still_works_types_inferred():
    old = Manifest(name="old", version="1", runtime="m:C",
                   default_options={"a": 1.0, "n": 3, "b": True, "s": "x", "auto": "auto", "free": None})
    assert [o.name for o in old.options] == ["a", "n", "b", "s", "auto", "free"]
    assert old.option_problems() == []
    values, warnings = old.resolve_options({"a": 2, "auto": 12.5, "free": "word", "s": "y"})
    assert values == {"a": 2, "auto": 12.5, "free": "word", "s": "y"} and warnings == []
    for bad, match in (({"a": "big"}, "option a must be a number"), ({"n": 1.5}, "option n must be an integer"),
                       ({"b": 1}, "option b must be true or false"), ({"s": 5}, "option s must be a string"),
                       ({"free": [1]}, "option free must be"), ({"a": None}, "option a cannot be null"),
                       ({"zz": 1}, "unknown option")):
        with pytest.raises(InputError, match=match):
            old.resolve_options(bad)
    schema = old.options_schema()
    assert schema["properties"]["n"] == {"type": "integer", "default": 3}
    assert schema["additionalProperties"] is False


def test_declared_ranges_choices_and_null_are_enforced_with_one_line():
    ok, _ = DECLARED.resolve_options({"gain": 5, "height_m": None, "cutoff_hz": 0, "look": "left"})
    assert ok == {"gain": 5, "height_m": None, "cutoff_hz": 0, "look": "left"}
    cases = [
        ({"gain": 0}, "option gain=0 is out of range: it must be a number in (0, 5]"),
        ({"gain": "big"}, "option gain must be a number in (0, 5], got 'big'"),
        ({"height_m": 11}, "option height_m=11 is out of range: it must be a number in [-10, 10] (m) or null"),
        ({"size_width": 4}, "an integer in [8, 2048] (px)"),
        ({"size_width": 64.5}, "option size_width must be an integer"),
        ({"cutoff_hz": "off"}, 'option cutoff_hz=\'off\' is not a choice: it must be a number >= 0 (Hz) or "auto"'),
        ({"cutoff_hz": -1}, "option cutoff_hz=-1 is out of range"),
        ({"look": "right"}, 'it must be "none" or "left"'),
        ({"look": None}, "option look cannot be null"),
        ({"gain": float("nan")}, "finite"),
    ]
    for options, message in cases:
        with pytest.raises(InputError) as err:
            DECLARED.resolve_options(options)
        assert message in str(err.value) and "\n" not in str(err.value), (options, str(err.value))


def test_deprecated_names_map_to_the_current_ones_with_a_warning():
    values, warnings = DECLARED.resolve_options({"height": 0.1, "size": 32})
    assert values == {"height_m": 0.1, "size_width": 32, "size_height": 32}
    assert len(warnings) == 2 and "option height is deprecated" in warnings[0] and "use height_m" in warnings[0]
    assert "size_width and size_height" in warnings[1]
    with pytest.raises(InputError, match="option size=4 is out of range"):
        DECLARED.resolve_options({"size": 4})
    with pytest.raises(InputError, match="pass only height_m"):
        DECLARED.resolve_options({"height": 0.1, "height_m": 0.2})
    schema = DECLARED.options_schema()["properties"]
    assert schema["height"]["deprecated"] is True and "height_m" in schema["height"]["description"]


def test_the_schema_carries_type_range_choices_unit_and_description():
    props = DECLARED.options_schema()["properties"]
    assert props["gain"] == {"type": "number", "exclusiveMinimum": 0.0, "maximum": 5.0, "default": 1.0,
                             "description": "how hard it pulls", "x-unit": "1"}
    assert props["height_m"]["anyOf"] == [{"type": "number", "minimum": -10.0, "maximum": 10.0}, {"type": "null"}]
    assert props["cutoff_hz"]["anyOf"] == [{"type": "number", "minimum": 0.0}, {"type": "string", "enum": ["auto"]}]
    assert props["look"] == {"type": "string", "enum": ["none", "left"], "default": "none", "description": "where to look"}
    json.dumps(DECLARED.options_schema(), allow_nan=False)
    assert DECLARED.default_options == {"gain": 1.0, "height_m": None, "size_width": 64, "size_height": 64,
                                        "cutoff_hz": "auto", "look": "none"}


@pytest.mark.parametrize(("option", "problem"), [
    (Option("gain", -1.0, minimum=0.0), "its default -1.0 does not fit"),
    (Option("gain", 1.0, type="flaot"), "unknown type"),
    (Option("gain", 1.0, minimum=2.0, maximum=1.0), "its range is empty"),
    (Option("look", "x", choices=("a", "b")), "does not fit"),
    (Option("look", 1, choices=("a",)), "choices are strings"),
    (Option("flag", True, minimum=0), "a range needs a number"),
    (Option("bad name", 1), "identifier"),
    (Option("gain", None, type="number"), "cannot be null"),
])
def test_inconsistent_declarations_are_named(option, problem):
    problems = option_problems((option,))
    assert problems and problem in problems[0], problems
    assert Manifest(name="x", version="1", runtime="m:C", options=(option,)).option_problems() == problems


def test_names_twice_and_defaults_that_disagree_are_problems():
    twice = (Option("a", 1.0), Option("a", 2.0), Option("b", 1.0, aliases=("a",)))
    problems = option_problems(twice)
    assert any("declared twice" in p for p in problems) and any("another option's name" in p for p in problems)
    m = Manifest(name="x", version="1", runtime="m:C", options=(Option("a", 1.0),), default_options={"a": 2.0, "b": 1})
    assert any("default_options says 2.0" in p for p in m.option_problems())
    assert m.default_options == {"a": 1.0, "b": 1}  # the declaration wins; b is inferred


def test_resolve_options_takes_a_bare_defaults_mapping():
    assert resolve_options({"a": 2}, {"a": 1.0}, "p").values == {"a": 2}
    with pytest.raises(InputError, match="for embodiment 'p'"):
        resolve_options({"b": 2}, {"a": 1.0}, "p")


@pytest.fixture
def badly_declared_plugin(tmp_path, monkeypatch):
    """An installed plugin whose option's default lies outside its own range."""
    (tmp_path / "egosim_badly_declared.py").write_text(
        "from egosim.plugin import Manifest, Option\n"
        "MANIFEST = Manifest(name='badly', version='0.1', runtime='egosim_badly_declared:X', "
        "options=(Option('gain', -1.0, 'negative default', minimum=0.0),))\n")
    dist = tmp_path / "egosim_badly_declared-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: egosim-badly-declared\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[egosim.embodiments]\nbadly = egosim_badly_declared:MANIFEST\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.warns(RuntimeWarning, match="badly"):
        registry.refresh()
    yield "badly"
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p != str(tmp_path)])
    sys.modules.pop("egosim_badly_declared", None)
    registry.refresh()


def test_a_plugin_with_inconsistent_declarations_is_listed_as_an_error(badly_declared_plugin):
    info = next(p for p in registry.discover() if p.name == badly_declared_plugin)
    assert info.status == "error" and "gain" in info.error and "does not fit" in info.error
    with pytest.raises(InputError, match="unavailable"):
        registry.get(badly_declared_plugin)


def test_conformance_fails_a_plugin_with_inconsistent_declarations(badly_declared_plugin, tmp_path):
    """The kit's own check, run in a child pytest on the badly declared plugin: it fails, naming the option."""
    test = tmp_path / "test_badly.py"
    test.write_text("from egosim.testing.conformance import EmbodimentConformance\n"
                    "class TestBadly(EmbodimentConformance):\n    plugin_name = 'badly'\n")
    out = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:randomly", str(test),
         "-k", "declared_options_are_consistent", "--rootdir", str(tmp_path)],
        capture_output=True, text=True, timeout=240, env={**__import__("os").environ, "PYTHONPATH": str(tmp_path)},
    )
    assert out.returncode == 1, out.stdout[-2000:]
    assert "1 failed" in out.stdout and "option 'gain': its default -1.0 does not fit" in out.stdout, out.stdout[-2000:]


def test_cli_a_wrongly_typed_or_out_of_range_option_exits_2_with_one_line(stick_plugin, tmp_path, capsys):
    """`--option bone_scale='"big"'` on the example plugin exited 1 (an internal error) before options had types."""
    from pathlib import Path

    import egosim.samples
    from egosim.cli import main

    sample = str(Path(egosim.samples.__file__).parent / "synthetic_infant.npz")
    for option, message in (('bone_scale="big"', "option bone_scale must be a number in (0, 10], got 'big'"),
                            ("bone_scale=-3", "option bone_scale=-3 is out of range: it must be a number in (0, 10]"),
                            ("pace=[1]", "option pace must be a number in [0, 100] (s/s), got [1]")):
        code = main(["retarget", sample, "--embodiment", stick_plugin, "--out", str(tmp_path / "out"), "--json",
                     "--frames", "0:5", "--option", option])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and message in err, (option, code, err)


def test_cli_lists_a_plugins_options(stick_plugin, capsys):
    from egosim.cli import main

    assert main(["plugins", "--options", stick_plugin]) == 0
    out = capsys.readouterr().out
    assert "bone_scale = 1.0: a number in (0, 10]" in out and "multiplies every segment's length" in out
    assert main(["plugins", "--options", stick_plugin, "--json"]) == 0
    schema = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert schema == json.loads(json.dumps(registry.get(stick_plugin).manifest.options_schema()))
    assert main(["plugins", "--options", "no-such-plugin"]) == 2
    assert "unknown embodiment 'no-such-plugin'" in capsys.readouterr().err


SAMPLES = (-1, 0, 0.5, 1, 3, 3.0, 5, 7.5, 11, 64.0, 1e6, 2049, -100.5, "auto", "off", "none", "left", "", None, True, False, [1], {"a": 1})


OLD = Manifest(name="old", version="1", runtime="m:C", default_options={
    "a": 1.0, "n": 3, "b": True, "s": "x", "auto": "auto", "free": None, "items": [1], "table": {"k": 1}})


@pytest.mark.parametrize("name", ["declared", "defaults-only", *(p.name for p in registry.discover() if p.manifest)])
def test_the_published_schema_says_what_the_validator_does(name):
    """A real JSON Schema validator (2020-12) agrees with egosim's on every sample value of every option: the
    schema in GET /plugins and the OpenAPI document is the truth about what a job accepts."""
    from jsonschema import Draft202012Validator

    manifest = {"declared": DECLARED, "defaults-only": OLD}.get(name) or next(
        p.manifest for p in registry.discover() if p.name == name)
    schema = manifest.options_schema()
    Draft202012Validator.check_schema(schema)
    validator = Draft202012Validator(schema)
    assert validator.is_valid(manifest.default_options)
    for name in schema["properties"]:
        for value in SAMPLES:
            try:
                manifest.resolve_options({name: value})
            except InputError:
                ours = False
            else:
                ours = True
            assert validator.is_valid({name: value}) == ours, (name, value)
    assert not validator.is_valid({"no_such_option": 1})


def test_an_integral_float_is_an_integer_as_in_json_schema():
    """JSON has one number type: 64.0 is valid for `type: integer`, so the validator takes it, as an int."""
    manifest = Manifest(name="ints", version="1", runtime="m:C",
                        options=(Option("n", 64, "samples", minimum=8, maximum=2048),))
    values, _ = manifest.resolve_options({"n": 64.0})
    assert values == {"n": 64} and type(values["n"]) is int
    with pytest.raises(InputError, match="must be an integer"):
        manifest.resolve_options({"n": 64.5})
