"""A report page published to remote storage (``store.results_url``: S3, GCS, any fsspec location), so that a
link to it opens in a browser on another machine, which a ``file://`` path on a worker never does.

The page and every local file it refers to (``src`` and ``href`` to a file under the page's folder: its
figures and videos, a dataset page's thumbnails and scene pages) are uploaded under ``URL/reports/<name>/``,
keeping their relative paths. Where the storage signs URLs (S3, GCS), the uploaded copy of the page refers
to each file by a signed URL, and the link returned is the page's signed URL: both open without
credentials until they expire (7 days, S3's longest). Elsewhere the page keeps its relative references and
the link is the page's location.
"""

import re
from pathlib import Path
from urllib.parse import unquote

import fsspec

#: How long signed links stay valid (S3 signs for at most 7 days).
SIGNED_SECONDS = 7 * 24 * 3600

_REFERENCE = re.compile(r'(?P<attr>\b(?:src|href))="(?P<ref>[^"#?:]+)"')


def local_references(html: str, folder: Path) -> list[str]:
    """The relative references of ``html`` to files under ``folder`` (in order of appearance, once each)."""
    inside, seen = folder.resolve(), []
    for match in _REFERENCE.finditer(html):
        ref = match["ref"]
        target = (folder / unquote(ref)).resolve()
        if ref not in seen and target.is_file() and target.is_relative_to(inside):
            seen.append(ref)
    return seen


def publish_report(page: Path, url: str, name: str, expires_s: int = SIGNED_SECONDS) -> str:
    """Upload ``page`` and its files under ``url/reports/<name>/``; returns the link to open (module docstring)."""
    page = Path(page)
    fs, root = fsspec.core.url_to_fs(f"{url.rstrip('/')}/reports/{name}")
    html = page.read_text(encoding="utf-8")
    refs = local_references(html, page.parent)
    for ref in refs:  # stored under the file's own name: a browser resolves the reference to it
        fs.put_file(str(page.parent / unquote(ref)), f"{root}/{unquote(ref)}")
    try:
        signed = {ref: fs.sign(f"{root}/{unquote(ref)}", expiration=expires_s) for ref in refs}
    except NotImplementedError:
        signed = None
    if signed:
        html = _REFERENCE.sub(lambda m: f'{m["attr"]}="{signed.get(m["ref"], m["ref"])}"', html)
    remote = f"{root}/{page.name}"
    with fs.open(remote, "wb") as handle:
        handle.write(html.encode("utf-8"))
    if signed is not None:
        return fs.sign(remote, expiration=expires_s)
    return fs.unstrip_protocol(remote)
