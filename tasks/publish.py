"""Publish a stage's PNG figures as a Prefect markdown artifact: inline
thumbnails (data URIs, so the UI shows them with no file server) and the
full-size paths."""

import base64
import contextlib
import re
from collections.abc import Iterator
from contextvars import ContextVar

import cv2
from prefect.artifacts import create_markdown_artifact
from prefect.context import TaskRunContext

from pastel_core.artifacts.models import ArtifactRef
from pastel_core.fileio.images import read_png
from pastel_core.fileio.store import ArtifactStore

_THUMB_WIDTH = 640


def _thumbnail_uri(path) -> str:
    image = read_png(path)
    scale = _THUMB_WIDTH / image.shape[1]
    if scale < 1:
        image = cv2.resize(image, (_THUMB_WIDTH, round(image.shape[0] * scale)), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", image[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 85])
    return "data:image/jpeg;base64," + base64.b64encode(buf.tobytes()).decode() if ok else ""


_SCOPE: ContextVar[tuple[str, ...]] = ContextVar("pastel_artifact_scope", default=())


@contextlib.contextmanager
def artifact_scope(*parts: str) -> Iterator[None]:
    """Inside, every artifact key ends with ``parts``: runs of one scene that must not replace each other's
    artifacts (the variants of an ablation) each get their own keys."""
    token = _SCOPE.set(_SCOPE.get() + parts)
    try:
        yield
    finally:
        _SCOPE.reset(token)


def artifact_key(*parts: str) -> str:
    """A Prefect artifact key (lowercase letters, digits and dashes) from name parts (and the scope's)."""
    return re.sub(r"[^a-z0-9-]+", "-", "-".join(parts + _SCOPE.get()).lower()).strip("-")


def publish_figures(stage: str, scene: str, figures: dict[str, ArtifactRef], store: ArtifactStore) -> None:
    """A markdown artifact keyed ``<stage>-<scene>``; no-op outside a task run."""
    if TaskRunContext.get() is None or not figures:
        return
    lines = [f"# {stage}: {scene}", ""]
    for name, ref in figures.items():
        path = store.verify(ref)
        lines += [f"## {name}", "", f"![{name}]({_thumbnail_uri(path)})", "", f"`{path}`", ""]
    create_markdown_artifact(markdown="\n".join(lines), key=artifact_key(stage, scene),
                             description=f"{stage} figures of {scene}")
