#!/usr/bin/env python3
"""Renders the user documentation as HTML pages into a folder: the guide that ships inside the add-on's zip
(scripts/package_addon.sh), opened by the Documentation button of Preferences > Add-ons (bl_info["doc_url"]).

    /usr/bin/python3 scripts/render_guide.py OUT_DIR

README.md, BENCHMARKS.md and docs/*.md become OUT_DIR/README.html, OUT_DIR/BENCHMARKS.html and OUT_DIR/docs/*.html
(the repository's layout, so the relative links between them still work once ".md" reads ".html"); docs/images is
copied. Markdown goes through Debian's python3-markdown (scripts/common.sh) when it is importable; otherwise each
page is its Markdown text, escaped, in <pre> (Python's standard library only), with a note on stderr.
"""

import html
import os
import re
import shutil
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PAGES = ["README.md", "BENCHMARKS.md"]  # then docs/*.md, sorted
ADD_ON_PAGE = "docs/addon.html"  # what bl_info["doc_url"] opens (addon/tmesh_layout/__init__.py)

TEMPLATE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ font-family: sans-serif; max-width: 60em; margin: 1em auto; padding: 0 1em; line-height: 1.45; }}
nav {{ font-size: 0.9em; border-bottom: 1px solid #ccc; padding-bottom: 0.5em; }}
code, pre {{ background: #f4f4f4; }}
pre {{ padding: 0.5em; overflow-x: auto; }}
table {{ border-collapse: collapse; }}
td, th {{ border: 1px solid #ccc; padding: 0.2em 0.4em; vertical-align: top; }}
img {{ max-width: 100%; }}
</style>
</head>
<body>
<nav>{nav}</nav>
{body}
</body>
</html>
"""


def pages(repo=REPO):
    """Markdown sources of the guide, relative to the repository: README.md, BENCHMARKS.md, docs/*.md."""
    docs = sorted("docs/" + n for n in os.listdir(os.path.join(repo, "docs")) if n.endswith(".md"))
    return [p for p in PAGES if os.path.isfile(os.path.join(repo, p))] + docs


def title_of(text, fallback):
    for line in text.splitlines():
        if line.startswith("# "):
            return line[2:].strip().replace("`", "")
    return fallback


def _markdown():
    try:
        import markdown
    except ImportError:
        return None
    return markdown


def _local_links_to_html(body):
    """href="x.md" / "x.md#a" (relative) -> "x.html" / "x.html#a"."""
    return re.sub(r'href="(?![a-z]+:)([^"#]*?)\.md(#[^"]*)?"', lambda m: 'href="%s.html%s"' % (m[1], m[2] or ""), body)


def render_page(text, md=None):
    if md is None:
        return "<pre>%s</pre>" % html.escape(text)
    return _local_links_to_html(md.markdown(text, extensions=["tables", "fenced_code", "toc"], output_format="html"))


def render(out, repo=REPO):
    """Writes the guide into ``out``; returns the written page paths relative to ``out``."""
    md = _markdown()
    if md is None:
        print("render_guide: python3-markdown is not installed; the guide's pages are plain text", file=sys.stderr)
    sources = pages(repo)
    texts = {}
    for src in sources:
        with open(os.path.join(repo, src), encoding="utf-8") as f:
            texts[src] = f.read()
    written = []
    for src in sources:
        dst = src[:-3] + ".html"
        depth = dst.count("/")
        nav = " &middot; ".join(
            '<a href="%s">%s</a>' % ("../" * depth + other[:-3] + ".html",
                                     html.escape("Overview" if other == "README.md" else title_of(texts[other], other)))
            for other in sources)
        page = TEMPLATE.format(title=html.escape(title_of(texts[src], src)), nav=nav, body=render_page(texts[src], md))
        path = os.path.join(out, dst)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, "w", encoding="utf-8") as f:
            f.write(page)
        written.append(dst)
    images = os.path.join(repo, "docs", "images")
    if os.path.isdir(images):
        shutil.copytree(images, os.path.join(out, "docs", "images"), dirs_exist_ok=True)
    return written


def main(argv):
    if len(argv) != 1:
        print("usage: render_guide.py OUT_DIR", file=sys.stderr)
        return 2
    written = render(argv[0])
    if ADD_ON_PAGE not in written:
        print("render_guide: %s was not written" % ADD_ON_PAGE, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
