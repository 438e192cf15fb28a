"""Generate the README's reference sections and the pipeline diagram.

``python tools/make_docs.py``          rewrite the README's generated sections (CLI reference from
                                       :func:`lipcal.cli.build_parser`, profile format from
                                       ``lipcal/data/profile.schema.json``) and draw ``docs/pipeline.png``.
``python tools/make_docs.py --check``  exit 1 if the README's generated sections are out of date.

The generated sections sit between marker comments ``<!-- BEGIN GENERATED: NAME -->`` and
``<!-- END GENERATED: NAME -->``; everything outside them is written by hand.
``tests/test_docs.py`` regenerates the sections in memory and compares them with the README.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SCHEMA = ROOT / "lipcal" / "data" / "profile.schema.json"
PIPELINE_PNG = ROOT / "docs" / "pipeline.png"
HELP_WIDTH = 100   # fixed, so the reference does not depend on the terminal

SECTIONS = ("cli", "profile-format")


def _begin(name):
    return f"<!-- BEGIN GENERATED: {name} (tools/make_docs.py; do not edit by hand) -->"


def _end(name):
    return f"<!-- END GENERATED: {name} -->"


# ------------------------------------------------------------ CLI reference
def _fixed_width(parser):
    parser.formatter_class = lambda prog: argparse.HelpFormatter(prog, width=HELP_WIDTH, max_help_position=32)
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                _fixed_width(sub)


def _walk(parser, path=()):
    """Yield (command words, parser) depth first, in declaration order."""
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _walk(sub, path + (name,))


def cli_reference(parser=None):
    """Markdown of every command's ``--help``, from the parser itself."""
    if parser is None:
        from lipcal.cli import build_parser

        parser = build_parser()
    _fixed_width(parser)
    out = ["Every command's `--help`, generated from the parser (`lipcal COMMAND --help` prints the same).", ""]
    for path, p in _walk(parser):
        title = " ".join(("lipcal",) + path)
        out += [f"#### `{title}`", "", "```text", p.format_help().rstrip(), "```", ""]
    return "\n".join(out).rstrip() + "\n"


# ------------------------------------------------------------ profile format
def _type_of(node, defs):
    if "$ref" in node:
        return f"[{node['$ref'].rsplit('/', 1)[-1]}](#{_anchor(node['$ref'].rsplit('/', 1)[-1])})"
    if "const" in node:
        return f"`{json.dumps(node['const'], ensure_ascii=False)}`"
    if "enum" in node:
        return " \\| ".join(f"`{json.dumps(v)}`" for v in node["enum"])
    if "oneOf" in node:
        return " or ".join(_type_of(n, defs) for n in node["oneOf"])
    if "allOf" in node:
        return _type_of(node["allOf"][0], defs)
    t = node.get("type", "any")
    t = " or ".join(t) if isinstance(t, list) else t
    if t == "array" and "items" in node:
        n = ""
        if node.get("minItems") is not None and node.get("minItems") == node.get("maxItems"):
            n = f" of {node['minItems']}"
        t = f"array{n} of {_type_of(node['items'], defs)}"
    if t == "object" and "properties" not in node and isinstance(node.get("additionalProperties"), dict):
        t = f"object of {_type_of(node['additionalProperties'], defs)}"
    return t


def _bounds(node):
    parts = []
    for key, sym in (("minimum", ">="), ("exclusiveMinimum", ">"), ("maximum", "<="), ("exclusiveMaximum", "<")):
        if key in node:
            parts.append(f"{sym} {node[key]}")
    if "allOf" in node:
        for extra in node["allOf"][1:]:
            mean = extra.get("properties", {}).get("mean", {})
            parts += [f"mean {b}" for b in _bounds(mean).split("; ") if b]
    if "pattern" in node:
        parts.append(f"pattern `{node['pattern']}`")
    return "; ".join(parts)


def _anchor(name):
    return f"def-{name}".lower().replace("_", "-")


def _rows(node, defs, prefix, required=()):
    rows = []
    for name, child in node.get("properties", {}).items():
        key = f"{prefix}{name}"
        desc = child.get("description", "")
        if "allOf" in child and not desc:
            desc = child["allOf"][0].get("description", "")
        bounds = _bounds(child)
        rows.append((f"`{key}`", _type_of(child, defs), "yes" if name in required else "", desc, bounds))
        if "properties" in child and "$ref" not in child:
            rows += _rows(child, defs, key + ".", child.get("required", ()))
    return rows


def _table(rows):
    out = ["| field | type | required | meaning | constraint |", "|---|---|---|---|---|"]
    for r in rows:
        out.append("| " + " | ".join(c.replace("|", "\\|") if i not in (1,) else c for i, c in enumerate(r)) + " |")
    return out


def profile_format(schema=None):
    """Markdown tables of the profile's fields, from its JSON Schema."""
    if schema is None:
        schema = json.loads(SCHEMA.read_text(encoding="utf-8"))
    defs = schema.get("$defs", {})
    out = [f"Generated from `lipcal/data/profile.schema.json` ({schema.get('title', '')}). "
           + schema.get("description", ""), "",
           "A profile is one JSON object (`lipcal profile schema` prints the schema, `lipcal profile check FILE` "
           "validates a file against it and the model):", ""]
    out += _table(_rows(schema, defs, "", schema.get("required", ())))
    for name, node in defs.items():
        out += ["", f'<a id="{_anchor(name)}"></a>', f"##### `{name}`", ""]
        if "description" in node:
            out += [node["description"], ""]
        if "oneOf" in node:
            for i, alt in enumerate(node["oneOf"], 1):
                model = alt.get("properties", {}).get("model", {}).get("const", f"variant {i}")
                out += [f"`{name}` variant `{model}`" + (f": {alt['description']}" if "description" in alt else ""), ""]
                out += _table(_rows(alt, defs, "", alt.get("required", ()))) + [""]
        elif "properties" in node:
            out += _table(_rows(node, defs, "", node.get("required", ())))
        elif "allOf" in node:
            out += [f"An {_type_of(node, defs)} with {_bounds(node)}."]
        else:
            out += [f"{_type_of(node, defs)}" + (f", items {_bounds(node['items'])}" if "items" in node else "") + "."]
    return "\n".join(out).rstrip() + "\n"


# ------------------------------------------------------------ README splicing
def generated_sections():
    return {"cli": cli_reference(), "profile-format": profile_format()}


def splice(text, sections):
    """Replace each marked section of ``text`` with its new body; a missing marker pair is an error."""
    for name, body in sections.items():
        pattern = re.compile(re.escape(_begin(name)) + r"\n.*?" + re.escape(_end(name)), re.S)
        if not pattern.search(text):
            raise SystemExit(f"make_docs: README has no '{_begin(name)}' ... '{_end(name)}' section")
        text = pattern.sub(lambda _m: f"{_begin(name)}\n{body}{_end(name)}", text, count=1)
    return text


def extract(text, name):
    """The current body of one generated section (None if the markers are missing)."""
    m = re.search(re.escape(_begin(name)) + r"\n(.*?)" + re.escape(_end(name)), text, re.S)
    return None if m is None else m.group(1)


# ------------------------------------------------------------ pipeline diagram
def draw_pipeline(path=PIPELINE_PNG):
    """Draw the pipeline (video -> profile -> synthesizer -> evaluation) as a PNG with matplotlib."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

    boxes = {
        # name: (x, y, title, detail, colour)
        "video": (0.8, 4.0, "speech video(s)", "MP4/MOV, one per rate\nor one with pauses", "#dddddd"),
        "track": (3.2, 5.0, "lipcal track", "Haar face + lip colour,\noptical flow, RTS smoother\n-> 6 lip points (px)", "#cfe2f3"),
        "rate": (3.2, 3.0, "lipcal rate", "audio syllable nuclei\nor transcript\n-> rate R per utterance", "#cfe2f3"),
        "gestures": (5.7, 5.0, "gestures", "px -> mm (mouth width),\npiecewise 2nd-order fit\n-> s, v = s/(T/4) per gesture", "#d9ead3"),
        "identify": (5.7, 3.0, "identify", "SINDy / step-response\nleast squares\n-> wn, xi per lip", "#d9ead3"),
        "infer": (8.2, 4.0, "infer (emcee)", "posterior of xi, F(R)/m\n(R1..R3, C, D), strategy\n(speed share lambda)", "#d9ead3"),
        "profile": (10.6, 4.0, "profile.json", "every number:\nmean, sd, 95% interval\n+ HTML report", "#fff2cc"),
        "synth": (10.6, 1.6, "lipcal synth", "text + rate -> visemes,\ncoarticulation, eq. 12 s,\nmuscles -> MP4 / curves", "#f4cccc"),
        "eval": (8.2, 1.6, "lipcal eval", "VCMRT + DAM study,\nscores vs Table 1,\nobjective DTW agreement", "#f4cccc"),
        "model": (10.6, 6.4, "lipcal model", "eqs. 5-12 calculator\n(s from v, v from s)", "#fff2cc"),
    }
    arrows = [("video", "track"), ("video", "rate"), ("track", "gestures"), ("gestures", "identify"),
              ("rate", "gestures"), ("gestures", "infer"), ("identify", "infer"), ("infer", "profile"),
              ("profile", "synth"), ("synth", "eval"), ("profile", "model")]
    w, h = 2.1, 1.25
    fig, ax = plt.subplots(figsize=(12.5, 5.4), dpi=110)
    ax.set_xlim(-0.4, 11.9)
    ax.set_ylim(0.4, 7.3)
    ax.axis("off")
    for x, y, title, detail, colour in boxes.values():
        ax.add_patch(FancyBboxPatch((x - w / 2, y - h / 2), w, h, boxstyle="round,pad=0.04",
                                    fc=colour, ec="#444444", lw=1.0))
        ax.text(x, y + h / 2 - 0.2, title, ha="center", va="center", fontsize=10.5, weight="bold")
        ax.text(x, y - 0.12, detail, ha="center", va="center", fontsize=8.2, linespacing=1.25)

    def edge(a, b):
        (xa, ya), (xb, yb) = boxes[a][:2], boxes[b][:2]
        dx, dy = xb - xa, yb - ya
        # leave and enter each box on the side facing the other one
        if abs(dx) * h >= abs(dy) * w:
            sa = (xa + w / 2 * (1 if dx > 0 else -1), ya + (dy / abs(dx)) * w / 2 if dx else ya)
            sb = (xb - w / 2 * (1 if dx > 0 else -1), yb - (dy / abs(dx)) * w / 2 if dx else yb)
        else:
            sa = (xa, ya + h / 2 * (1 if dy > 0 else -1))
            sb = (xb, yb - h / 2 * (1 if dy > 0 else -1))
        ax.add_patch(FancyArrowPatch(sa, sb, arrowstyle="-|>", mutation_scale=13, lw=1.2, color="#333333",
                                     shrinkA=2, shrinkB=2))

    for a, b in arrows:
        edge(a, b)
    ax.text(5.7, 6.85, "calibration: lipcal fit  (track -> rate -> gestures -> identify -> infer -> profile)",
            ha="center", fontsize=10, style="italic")
    ax.text(9.4, 0.62, "synthesis and evaluation", ha="center", fontsize=10, style="italic")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    fig.savefig(tmp, format="png", metadata={"Software": None})
    plt.close(fig)
    tmp.replace(path)
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the README's generated sections are stale")
    ap.add_argument("--no-diagram", action="store_true", help="do not redraw docs/pipeline.png")
    args = ap.parse_args(argv)
    text = README.read_text(encoding="utf-8")
    new = splice(text, generated_sections())
    if args.check:
        if new != text:
            print("README.md generated sections are out of date: run python tools/make_docs.py")
            return 1
        print("README.md generated sections are up to date")
        return 0
    if new != text:
        tmp = README.with_name(".README.md.tmp")
        tmp.write_text(new, encoding="utf-8")
        tmp.replace(README)
        print("README.md: generated sections rewritten")
    if not args.no_diagram:
        print(f"{draw_pipeline().relative_to(ROOT)}: drawn")
    return 0


if __name__ == "__main__":
    sys.exit(main())
