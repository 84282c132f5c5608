"""Check a built site: every internal link and anchor resolves, and every notebook shows its stored outputs.

    python docs/check_site.py out/site

Sphinx's ``-W`` already fails on a Markdown link to a missing page; this checks the HTML it wrote, so it also
catches a missing ``#anchor``, an image or download that was not copied, and a theme or template link that points
nowhere. External links (``http(s)://``, ``mailto:``, ``data:``) are not followed: the build must work offline.

The notebook check compares each ``notebooks/*.ipynb`` with its page: every stored PNG (MyST-NB names an output
image by the SHA-256 of its bytes), every HTML output (the animations: HTML and JavaScript), every widget view
and the first line of every printed output must be on the page. Prints one line per problem and exits 1 if
there is any, else a summary and 0.
"""

from __future__ import annotations

import base64
import hashlib
import html as html_text
import json
import re
import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

REPOSITORY = Path(__file__).resolve().parents[1]
LINK_ATTRIBUTES = {"a": "href", "link": "href", "img": "src", "script": "src", "iframe": "src", "source": "src"}
EXTERNAL_SCHEMES = {"http", "https", "mailto", "data", "javascript", "tel", "ftp"}


class _PageParser(HTMLParser):
    """Collects a page's link targets (tag, URL) and the ids and names its elements define."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.links: list[tuple[str, str]] = []
        self.anchors: set[str] = set()

    def handle_starttag(self, tag, attrs):
        attributes = dict(attrs)
        for key in ("id", "name"):
            if attributes.get(key):
                self.anchors.add(attributes[key])
        wanted = LINK_ATTRIBUTES.get(tag)
        if wanted and attributes.get(wanted):
            self.links.append((tag, attributes[wanted]))


def parse_page(path: Path) -> _PageParser:
    parser = _PageParser()
    parser.feed(path.read_text(encoding="utf-8", errors="replace"))
    return parser


def site_pages(site: Path) -> list[Path]:
    """The HTML pages of ``site``: not the theme's Jinja fragments that it copies into ``_static/``."""
    return [path for path in sorted(site.rglob("*.html")) if "_static" not in path.relative_to(site).parts]


def broken_links(site: Path) -> tuple[list[str], int]:
    """(problems, links checked) over every HTML page of ``site``."""
    pages = {path.resolve(): parse_page(path) for path in site_pages(site)}
    problems, checked = [], 0
    for page, parsed in pages.items():
        for tag, url in parsed.links:
            parts = urlsplit(url)
            if parts.scheme in EXTERNAL_SCHEMES or parts.netloc or url.startswith("//"):
                continue
            checked += 1
            target = page if not parts.path else (page.parent / unquote(parts.path)).resolve()
            if target.is_dir():
                target = target / "index.html"
            where = f"{page.relative_to(site.resolve())}: <{tag}> {url}"
            if not target.is_file():
                problems.append(f"{where}: no such file")
                continue
            fragment = unquote(parts.fragment)
            if fragment and target.suffix == ".html":
                if target not in pages:
                    pages[target] = parse_page(target)
                if fragment not in pages[target].anchors:
                    problems.append(f"{where}: no anchor #{fragment} in {target.name}")
    return problems, checked


def missing_outputs(site: Path, notebooks: list[Path]) -> tuple[list[str], int]:
    """(problems, outputs checked): the stored outputs of each notebook that its page does not show."""
    problems, checked = [], 0
    for notebook in notebooks:
        page = site / notebook.relative_to(REPOSITORY).with_suffix(".html")
        if not page.is_file():
            problems.append(f"{notebook.name}: no page {page.relative_to(site)}")
            continue
        html = page.read_text(encoding="utf-8", errors="replace")
        cells = json.loads(notebook.read_text(encoding="utf-8"))["cells"]
        for number, cell in enumerate(cells):
            for output in cell.get("outputs", []):
                data = output.get("data", {})
                where = f"{notebook.name} cell {number}"
                if output.get("output_type") == "stream":
                    lines = [line for line in "".join(output.get("text", "")).splitlines() if line.strip()]
                    if lines:
                        checked += 1
                        if html_text.escape(lines[0].strip(), quote=False) not in html:
                            problems.append(f"{where}: its printed output ({lines[0][:40]!r}...) is not on the page")
                    continue
                if "application/vnd.jupyter.widget-view+json" in data:
                    checked += 1
                    model = data["application/vnd.jupyter.widget-view+json"].get("model_id", "")
                    if model not in html:
                        problems.append(f"{where}: widget view {model} not on the page")
                elif "text/html" in data:
                    checked += 1
                    stored = "".join(data["text/html"]).strip()
                    if stored not in html:
                        problems.append(f"{where}: its HTML output ({len(stored)} characters) is not on the page")
                elif "image/png" in data:
                    checked += 1
                    digest = hashlib.sha256(base64.b64decode("".join(data["image/png"]))).hexdigest()
                    if f"_images/{digest}.png" not in html or not (site / "_images" / f"{digest}.png").is_file():
                        problems.append(f"{where}: its PNG output ({digest[:12]}...) is not on the page")
    return problems, checked


def unreadable_docstrings(site: Path) -> tuple[list[str], int]:
    """API pages whose docstrings show reStructuredText literally (a doubled backtick) or as a code box that does
    not wrap: the docstring bodies are meant to read as written, wrapped (docs/conf.py, docstring_body_html)."""
    problems, pages = [], sorted((site / "docs" / "api").glob("singlib.*.html"))
    for page in pages:
        text = page.read_text(encoding="utf-8")
        if "``" in re.sub(r"<(pre|code)[^>]*>.*?</\1>", "", text, flags=re.S):
            problems.append(f"{page.relative_to(site)}: a docstring shows ``literal`` backticks")
        if 'class="highlight-text' in text:
            problems.append(f"{page.relative_to(site)}: a docstring body is a code block (it does not wrap)")
    return problems, len(pages)


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python docs/check_site.py SITE_FOLDER", file=sys.stderr)
        return 2
    site = Path(argv[0])
    if not (site / "docs" / "index.html").is_file():
        print(f"{site}: not a built site (no docs/index.html); build it with `bash run.sh docs`", file=sys.stderr)
        return 2
    notebooks = sorted((REPOSITORY / "notebooks").glob("*.ipynb"))
    link_problems, links = broken_links(site)
    output_problems, outputs = missing_outputs(site, notebooks)
    docstring_problems, api_pages = unreadable_docstrings(site)
    for problem in link_problems + output_problems + docstring_problems:
        print(problem)
    pages = len(site_pages(site))
    print(f"{pages} pages: {links} internal links checked, {len(link_problems)} broken; {len(notebooks)} notebooks: "
          f"{outputs} stored outputs checked, {len(output_problems)} missing; {api_pages} API pages, "
          f"{len(docstring_problems)} with unreadable docstrings")
    return 1 if link_problems or output_problems or docstring_problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
