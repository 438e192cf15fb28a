"""The README's generated reference sections match the parser and the schema; its commands parse."""

import importlib.util
import re
import shlex
import struct
from pathlib import Path

import pytest

from lipcal.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]

README = ROOT / "README.md"


@pytest.fixture(scope="module")
def make_docs():
    spec = importlib.util.spec_from_file_location("make_docs", ROOT / "tools" / "make_docs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def readme():
    return README.read_text(encoding="utf-8")


@pytest.mark.parametrize("section", ["cli", "profile-format"])
def test_generated_section_is_up_to_date(make_docs, readme, section):
    current = make_docs.extract(readme, section)
    assert current is not None, f"README has no generated '{section}' section"
    fresh = make_docs.generated_sections()[section]
    assert current == fresh, f"README section '{section}' is stale: run python tools/make_docs.py"


def test_cli_reference_covers_every_command(make_docs, readme):
    body = make_docs.extract(readme, "cli")
    for path, _ in make_docs._walk(build_parser()):
        assert f"#### `{' '.join(('lipcal',) + path)}`" in body


def test_profile_format_names_every_schema_field(make_docs, readme):
    import json

    body = make_docs.extract(readme, "profile-format")
    schema = json.loads(make_docs.SCHEMA.read_text(encoding="utf-8"))
    for name in schema["properties"]:
        assert f"`{name}`" in body
    for name, node in schema["$defs"]["region"]["properties"].items():
        assert f"`{name}`" in body


def test_splice_is_idempotent_and_keeps_hand_written_text(make_docs, readme):
    sections = make_docs.generated_sections()
    once = make_docs.splice(readme, sections)
    assert make_docs.splice(once, sections) == once
    outside = re.sub(r"<!-- BEGIN GENERATED.*?<!-- END GENERATED: [a-z-]+ -->", "", readme, flags=re.S)
    assert outside == re.sub(r"<!-- BEGIN GENERATED.*?<!-- END GENERATED: [a-z-]+ -->", "", once, flags=re.S)


def _readme_commands(text):
    """Every ``lipcal ...`` line of the README's command blocks (not ```text output, not the generated help)."""
    text = re.sub(r"<!-- BEGIN GENERATED.*?<!-- END GENERATED: [a-z-]+ -->", "", text, flags=re.S)
    commands = []
    for lang, block in re.findall(r"```([a-z]*)\n(.*?)```", text, flags=re.S):
        if lang == "text":       # program output, not commands
            continue
        joined = block.replace("\\\n", " ")
        for line in joined.splitlines():
            words = shlex.split(line, comments=True)
            if words and words[0] in ("lipcal", ".venv/bin/lipcal", "$(BIN)/lipcal"):
                commands.append(words[1:])
    return commands


def test_readme_has_commands():
    # the quick start runs fit, synth and eval at least
    used = {c[0] for c in _readme_commands(README.read_text(encoding="utf-8")) if c}
    assert {"fit", "synth", "eval"} <= used


@pytest.mark.parametrize("argv", _readme_commands(README.read_text(encoding="utf-8")), ids=" ".join)
def test_readme_command_parses(argv):
    parser = build_parser()
    try:
        parser.parse_args(argv)
    except SystemExit as exc:  # argparse exits 2 on a bad command line (and 0 for --help / --version)
        assert exc.code == 0, f"README command does not parse: lipcal {' '.join(argv)}"


def test_pipeline_diagram_is_drawn(make_docs, tmp_path):
    out = make_docs.draw_pipeline(tmp_path / "pipeline.png")
    head = out.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", head[16:24])
    assert width > 800 and height > 300
    committed = ROOT / "docs" / "pipeline.png"
    assert committed.is_file() and committed.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "docs/pipeline.png" in README.read_text(encoding="utf-8")
