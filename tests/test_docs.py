"""The documentation: generated pages up to date, commands that parse, links that resolve."""

import json
import re
import shlex
import struct
from pathlib import Path

import pytest

from lipcal.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]

README = ROOT / "README.md"

#: Every hand-written or generated Markdown page of the documentation.
DOC_PAGES = sorted([README, ROOT / "CHANGELOG.md", ROOT / "tools" / "README.md", *(ROOT / "docs").rglob("*.md")])


def _load_make_docs():
    import tools.make_docs

    return tools.make_docs


@pytest.fixture(scope="module")
def make_docs():
    return _load_make_docs()


def _rel(path):
    try:
        return str(path.relative_to(ROOT))
    except ValueError:      # outside the repository
        return str(path)


# ------------------------------------------------------------ generated pages
@pytest.mark.parametrize("name", ["cli", "profile-format"])
def test_generated_page_is_up_to_date(make_docs, name):
    path = make_docs.PAGES[name]
    assert path.is_file(), f"{_rel(path)} is missing: run python tools/make_docs.py"
    fresh = make_docs.generated_pages()[name]
    assert path.read_text(encoding="utf-8") == fresh, f"{_rel(path)} is stale: run python tools/make_docs.py"


def test_make_docs_check_agrees(make_docs, capsys):
    assert make_docs.main(["--check"]) == 0
    assert "up to date" in capsys.readouterr().out


def test_cli_reference_covers_every_command(make_docs):
    body = make_docs.PAGES["cli"].read_text(encoding="utf-8")
    for path, _ in make_docs._walk(build_parser()):
        assert f"## `{' '.join(('lipcal',) + path)}`" in body


def test_profile_format_names_every_schema_field(make_docs):
    body = make_docs.PAGES["profile-format"].read_text(encoding="utf-8")
    schema = json.loads(make_docs.SCHEMA.read_text(encoding="utf-8"))
    for name in schema["properties"]:
        assert f"`{name}`" in body
    for name in schema["$defs"]["region"]["properties"]:
        assert f"`{name}`" in body


def test_readme_points_to_the_reference_pages():
    text = README.read_text(encoding="utf-8")
    for target in ("docs/cli.md", "docs/profile-format.md", "docs/model.md", "docs/quality.md",
                   "docs/limitations.md", "CHANGELOG.md", "docs/pipeline.png"):
        assert f"]({target}" in text, f"README does not link {target}"


def test_pipeline_diagram_is_drawn(make_docs, tmp_path):
    out = make_docs.draw_pipeline(tmp_path / "pipeline.png")
    head = out.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", head[16:24])
    assert width > 800 and height > 300
    committed = ROOT / "docs" / "pipeline.png"
    assert committed.is_file() and committed.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ------------------------------------------------------------ commands
def _commands(text):
    """Every ``lipcal ...`` line of a page's command blocks (not ```text output)."""
    commands = []
    for lang, block in re.findall(r"```([a-z]*)\n(.*?)```", text, flags=re.S):
        if lang == "text":       # program output, not commands
            continue
        joined = block.replace("\\\n", " ")
        for line in joined.splitlines():
            try:
                words = shlex.split(line, comments=True)
            except ValueError:   # Python or prose with an unbalanced quote: not a shell line
                continue
            if words and words[0] in ("lipcal", ".venv/bin/lipcal", "$(BIN)/lipcal"):
                commands.append(words[1:])
    return commands


_DOC_COMMANDS = [(_rel(page), argv) for page in DOC_PAGES for argv in _commands(page.read_text(encoding="utf-8"))]


def test_readme_has_commands():
    # the quick start runs fit and synth, and names eval
    used = {c[0] for c in _commands(README.read_text(encoding="utf-8")) if c}
    assert {"fit", "synth", "eval"} <= used


@pytest.mark.parametrize("page,argv", _DOC_COMMANDS, ids=[f"{p}: {' '.join(a)}" for p, a in _DOC_COMMANDS])
def test_documented_command_parses(page, argv):
    parser = build_parser()
    try:
        parser.parse_args(argv)
    except SystemExit as exc:  # argparse exits 2 on a bad command line (and 0 for --help / --version)
        assert exc.code == 0, f"{page}: command does not parse: lipcal {' '.join(argv)}"


# ------------------------------------------------------------ links
def _strip_code(text):
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    return re.sub(r"`[^`\n]*`", "", text)


def _slug(heading):
    """GitHub's anchor for a heading."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading).replace("`", "")
    text = re.sub(r"[^\w\- ]", "", text.strip().lower())
    return text.replace(" ", "-")


def _anchors(path):
    text = path.read_text(encoding="utf-8")
    anchors = set(re.findall(r'<a id="([^"]+)"></a>', text))
    seen = {}
    for line in re.sub(r"```.*?```", "", text, flags=re.S).splitlines():
        m = re.match(r"#{1,6} (.+)", line)
        if m:
            slug = _slug(m.group(1))
            n = seen.get(slug, 0)
            anchors.add(slug if n == 0 else f"{slug}-{n}")
            seen[slug] = n + 1
    return anchors


def _links(path):
    return re.findall(r"!?\[[^\]]*\]\(([^)\s]+)\)", _strip_code(path.read_text(encoding="utf-8")))


def test_slug_follows_github():
    assert _slug("What the paper leaves open, and how lipcal decides") == \
        "what-the-paper-leaves-open-and-how-lipcal-decides"
    assert _slug("The `lipcal fit` pipeline (eqs. 1-3)") == "the-lipcal-fit-pipeline-eqs-1-3"


@pytest.mark.parametrize("page", DOC_PAGES, ids=_rel)
def test_links_resolve(page):
    broken = []
    for link in _links(page):
        if re.match(r"[a-z]+:", link):          # https:, mailto:
            continue
        target, _, anchor = link.partition("#")
        dest = page if not target else (page.parent / target).resolve()
        if not dest.exists():
            broken.append(f"{link} (no such file)")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            broken.append(f"{link} (no anchor #{anchor} in {_rel(dest)})")
    assert not broken, f"{_rel(page)}: " + "; ".join(broken)


def test_every_doc_page_is_linked():
    linked = {(page.parent / link.partition("#")[0]).resolve()
              for page in DOC_PAGES for link in _links(page) if not re.match(r"[a-z]+:", link)}
    orphans = [_rel(p) for p in DOC_PAGES if p != README and p.resolve() not in linked]
    assert not orphans, f"pages no other page links: {orphans}"
