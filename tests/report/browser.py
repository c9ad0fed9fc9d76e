"""A page in headless Chromium, as a reader sees it: Debian's ``chromium`` driven by Playwright.

Nothing is installed here: without ``chromium`` on PATH (``.ci/run`` installs it) or the
``playwright`` package the callers skip with the reason :func:`unavailable` gives. Every request
that is not a ``file:`` URL is refused and recorded, so a page that needs the network fails.

``python -m tests.report.browser PAGE.html OUT.png`` takes a full-page screenshot (docs/).
"""

import json
import shutil
import sys
from contextlib import contextmanager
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


@contextmanager
def playwright_session():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        yield p


@contextmanager
def opened(p, page_html: Path, args: tuple[str, ...] = (), width: int = 1280):
    """``page_html`` open in headless Chromium (software WebGL), launched by the Playwright session ``p``
    with ``args``; yields ``(page, problems)``: ``problems`` collects refused (non-file) requests, failed
    loads, console errors and uncaught exceptions."""
    problems: list[str] = []
    browser = p.chromium.launch(executable_path=chromium_path(), args=["--no-sandbox", *args])
    try:
        page = browser.new_page(viewport={"width": width, "height": 900})
        page.on("console", lambda msg: problems.append(f"console: {msg.text}") if msg.type == "error" else None)
        page.on("pageerror", lambda exc: problems.append(f"exception: {exc}"))
        page.on("requestfailed", lambda req: problems.append(f"failed: {req.url}"))

        def route(r):
            if r.request.url.startswith("file:"):
                return r.continue_()
            problems.append(f"refused: {r.request.url}")
            return r.abort()

        page.route("**/*", route)
        page.goto(Path(page_html).resolve().as_uri(), wait_until="load")
        yield page, problems
    finally:
        browser.close()


def view_page(page_html: Path, screenshot: Path | None = None, width: int = 1280) -> PageView:
    """Open ``page_html`` from disk, wait until it and its pictures loaded, read what it shows."""
    with playwright_session() as p, opened(p, page_html, width=width) as (page, problems):
        page.wait_for_function("[...document.images].every(i => i.complete)", timeout=30_000)
        found = page.evaluate(_CHECK_MEDIA)
        if screenshot is not None:
            page.screenshot(path=str(screenshot), full_page=True)
    kinds = {kind: [x.split(": ", 1)[1] for x in problems if x.startswith(kind + ":")]
             for kind in ("refused", "failed", "console", "exception")}
    return PageView(found["images"], found["videos"], found["metrics"], found["links"], kinds["refused"],
                    kinds["failed"], kinds["console"] + kinds["exception"])


def _inlined(page_html: Path) -> Path:
    """A copy of the page, beside it, with the viewer's scripts inside it (the alternative to files
    beside it)."""
    html = page_html.read_text()
    for name in ("viewer-data.js", "viewer-scene.js", "viewer.js"):
        code = (page_html.parent / "report_files" / name).read_text()
        html = html.replace(f'<script src="report_files/{name}"></script>', f"<script>{code}</script>")
    copy = page_html.with_name("report-inlined.html")
    copy.write_text(html)
    return copy


_RENDERER = """(() => { const gl = document.createElement('canvas').getContext('webgl2');
    const ext = gl.getExtension('WEBGL_debug_renderer_info');
    return ext ? gl.getParameter(ext.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER); })()"""


def measure_viewer(run_dir: Path, frames: int = 30) -> dict:
    """The viewer of ``run_dir/report.html``: sizes, time to ready with its data beside the page and inside it,
    whether ``fetch`` of a file beside the page works, and ms per frame at the display size."""
    page_html = Path(run_dir) / "report.html"
    files = page_html.parent / "report_files"
    out = {"page_bytes": page_html.stat().st_size,
           "data_bytes": (files / "viewer-data.js").stat().st_size,
           "page_and_files_bytes": page_html.stat().st_size + sum(f.stat().st_size for f in files.iterdir())}
    ready = "document.getElementById('viewer').dataset.state === 'ready'"
    inlined = _inlined(page_html)
    with playwright_session() as p:
        for way, path in (("beside", page_html), ("inside", inlined)):
            times = []
            for _ in range(3):
                with opened(p, path) as (page, problems):
                    page.wait_for_function(ready, timeout=60_000)
                    times.append(page.evaluate("pastelViewer.readyMs"))
                    assert not problems, problems
            out[f"ready_ms_{way}"] = min(times)
        out["inlined_page_bytes"] = inlined.stat().st_size
        inlined.unlink()
        with opened(p, page_html) as (page, _):
            page.wait_for_function(ready, timeout=60_000)
            out["fetch_beside"] = page.evaluate(
                "fetch('report_files/viewer-data.js').then(r => 'loaded ' + r.status, e => String(e))")
            page.evaluate("pastelViewer.setOverlays(false); pastelViewer.input(0)")
            out["ms_per_frame"] = page.evaluate(f"pastelViewer.timeFrames({frames})")
            state = page.evaluate("pastelViewer.state()")
            out |= {"display": f"{state['width']}x{state['height']}", "gaussians": page.evaluate("pastelViewer.count"),
                    "renderer": page.evaluate(_RENDERER)}
    return out


if __name__ == "__main__":
    if sys.argv[1] == "viewer":  # python -m tests.report.browser viewer RUN
        print(json.dumps(measure_viewer(Path(sys.argv[2])), indent=2))
    else:  # python -m tests.report.browser PAGE.html OUT.png
        view = view_page(Path(sys.argv[1]), Path(sys.argv[2]))
        print(json.dumps({"images": len(view.images), "not_loaded": [i for i in view.images if not i["ok"]],
                          "refused": view.refused, "console_errors": view.console_errors}, indent=2))
