"""A page in headless Chromium, as a reader sees it: Debian's ``chromium`` driven by Playwright.

Nothing is installed here: without ``chromium`` on PATH (``.ci/run`` installs it) or the
``playwright`` package the callers skip with the reason :func:`unavailable` gives. Every request
that is not a ``file:`` URL is refused and recorded, so a page that needs the network fails.

``python -m tests.report.browser PAGE.html OUT.png`` takes a full-page screenshot (docs/).
"""

import json
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

_CHECK_MEDIA = """() => ({
  images: [...document.images].map(i => ({src: i.getAttribute('src'), ok: i.complete && i.naturalWidth > 0,
                                          width: i.naturalWidth, height: i.naturalHeight})),
  videos: [...document.querySelectorAll('video')].map(v => ({src: v.currentSrc, ok: v.readyState >= 2 && !v.error})),
  metrics: [...document.querySelectorAll('[data-metric]')].map(e => ({
      key: e.dataset.metric, value: e.dataset.value, shown: e.textContent.trim(),
      method: e.closest('tr') ? e.closest('tr').dataset.method ?? null : null,
      scene: e.closest('tr') ? e.closest('tr').dataset.scene ?? null : null,
      split: e.closest('table') ? e.closest('table').dataset.split || null : null,
      headline: !!e.closest('#headline')})),
  links: [...document.querySelectorAll('a[href]')].map(a => a.getAttribute('href')),
})"""


def chromium_path() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def unavailable() -> str | None:
    """Why the browser tests cannot run here, or None."""
    if chromium_path() is None:
        return "Debian's chromium is not installed (.ci/run installs it: scripts/system-deps.sh chromium)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright package is not installed (pip install -e '.[dev]')"
    return None


@dataclass
class PageView:
    images: list[dict]
    videos: list[dict]
    metrics: list[dict]
    links: list[dict]
    refused: list[str]  # URLs the page asked for that are not local files
    failed: list[str]  # local files that did not load
    console_errors: list[str]


def view_page(page_html: Path, screenshot: Path | None = None, width: int = 1280) -> PageView:
    """Open ``page_html`` from disk, wait until it and its pictures loaded, read what it shows."""
    from playwright.sync_api import sync_playwright

    refused, failed, errors = [], [], []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium_path(), args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": width, "height": 900})
            page.on("console", lambda msg: errors.append(msg.text) if msg.type == "error" else None)
            page.on("requestfailed", lambda req: failed.append(req.url))

            def route(r):
                if r.request.url.startswith("file:"):
                    return r.continue_()
                refused.append(r.request.url)
                return r.abort()

            page.route("**/*", route)
            page.goto(Path(page_html).resolve().as_uri(), wait_until="load")
            page.wait_for_function("[...document.images].every(i => i.complete)", timeout=30_000)
            found = page.evaluate(_CHECK_MEDIA)
            if screenshot is not None:
                page.screenshot(path=str(screenshot), full_page=True)
        finally:
            browser.close()
    return PageView(found["images"], found["videos"], found["metrics"], found["links"], refused, failed, errors)


if __name__ == "__main__":
    view = view_page(Path(sys.argv[1]), Path(sys.argv[2]))
    print(json.dumps({"images": len(view.images), "not_loaded": [i for i in view.images if not i["ok"]],
                      "refused": view.refused, "console_errors": view.console_errors}, indent=2))
