#!/usr/bin/env python3
"""Look at a riskmap report in a real browser: a full-page headless Chromium screenshot.

Usage (from the repository root, after `riskmap report DIR`):

    PYTHONPATH=src python scripts/report_screenshot.py DIR/report/index.html [--out shot.png]
        [--width 1400] [--height 9000]

It first checks the page without a browser (``riskmap.report.check.page_problems``: every image
and link present, alt texts, a caption on every table) and prints what is wrong. Then it looks
for Chromium (``chromium``, ``chromium-browser``, ``google-chrome``, ``google-chrome-stable``,
or the path in ``--browser``) and, where one is found, writes the screenshot (default: beside the
page, ``screenshot.png``) for a person to look at. Exit status: 0 when the page is sound and the
screenshot was written, 1 when the page has problems, 2 when no browser was found (the page check
still ran).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
"""Executable names tried in order."""
TIMEOUT_S = 120
"""Longest the browser may take to render the page [s]."""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("page", type=Path, help="the report's index.html")
    parser.add_argument("--out", type=Path, default=None, help="screenshot PNG")
    parser.add_argument("--browser", default=None, help="a Chromium executable")
    parser.add_argument("--width", type=int, default=1400, help="window width [px]")
    parser.add_argument("--height", type=int, default=9000, help="window height [px]")
    args = parser.parse_args()

    from riskmap.report.check import page_problems

    problems = page_problems(args.page)
    for line in problems:
        print(f"page: {line}", file=sys.stderr)
    browser = args.browser or next((b for b in BROWSERS if shutil.which(b)), None)
    if browser is None:
        print(f"no Chromium found (tried {', '.join(BROWSERS)}); page check only", file=sys.stderr)
        return 2
    out = (args.out or args.page.parent / "screenshot.png").resolve()
    command = [
        browser,
        "--headless=new",
        "--disable-gpu",
        "--no-sandbox",
        "--hide-scrollbars",
        f"--window-size={args.width},{args.height}",
        f"--screenshot={out}",
        args.page.resolve().as_uri(),
    ]
    subprocess.run(command, check=True, timeout=TIMEOUT_S, capture_output=True)
    print(out)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
