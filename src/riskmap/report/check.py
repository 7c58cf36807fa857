"""A report page checked without a browser: every image and link it names exists beside it,
every image has an alt text, every table a caption.

``page_problems(index_html)`` returns one line per problem ([] for a sound page). The look in a
real browser is ``scripts/report_screenshot.py`` (a headless Chromium screenshot, where one is
installed), which runs this check first.
"""

from __future__ import annotations

from html.parser import HTMLParser
from pathlib import Path


class _Page(HTMLParser):
    """Collects the files a page names and its tables without a caption."""

    def __init__(self) -> None:
        super().__init__()
        self.files: list[str] = []
        self.no_alt: list[str] = []
        self.tables = 0
        self.captions = 0

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        found = dict(attrs)
        if tag == "img":
            self.files.append(str(found.get("src")))
            if not found.get("alt"):
                self.no_alt.append(str(found.get("src")))
        elif tag == "a" and found.get("href") and "://" not in str(found["href"]):
            self.files.append(str(found["href"]))
        elif tag == "table" and found.get("class") != "meta":
            self.tables += 1
        elif tag == "caption":
            self.captions += 1


def page_problems(index_html: str | Path) -> list[str]:
    """What is wrong with the report page ``index_html``: files it names that are missing, images
    without alt text, tables without a caption (the header's table excepted)."""
    path = Path(index_html)
    if not path.is_file():
        return [f"{path} does not exist"]
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    problems = [f"missing file {name}" for name in page.files if not (path.parent / name).is_file()]
    problems += [f"image {name} has no alt text" for name in page.no_alt]
    if page.captions < page.tables:
        problems.append(f"{page.tables - page.captions} of {page.tables} tables have no caption")
    return problems
