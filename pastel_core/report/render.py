"""The report's templates (``templates/``, Jinja2, autoescaped) and what they are given."""

import functools
import math
import re
from dataclasses import dataclass
from pathlib import Path

import jinja2

import pastel_core
from pastel_core.fileio.atomic import atomic_write_text

TEMPLATES = Path(__file__).parent / "templates"


@dataclass(frozen=True)
class Metric:
    """A metric on the page: ``data-metric`` is ``key``, ``data-value`` the exact value (repr), the text
    ``shown`` (format_metric), so that a reader, or a test, can compare it with ``report.json``."""

    key: str
    value: float | None
    shown: str

    @property
    def exact(self) -> str:
        return "" if self.value is None or not math.isfinite(self.value) else repr(float(self.value))


def slug(name: str) -> str:
    """A file-name-safe form of a method or scene label: lowercase letters, digits and dashes."""
    return re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")


@functools.cache
def _environment() -> jinja2.Environment:
    return jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATES), autoescape=True,
                              undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True,
                              keep_trailing_newline=True)


def render_page(template: str, context: dict, path: Path) -> Path:
    """Render ``templates/<template>`` with ``context`` into ``path`` (atomically); returns ``path``."""
    html = _environment().get_template(template).render(version=pastel_core.__version__, **context)
    atomic_write_text(path, html)
    return path
