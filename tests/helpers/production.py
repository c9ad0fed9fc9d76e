"""Code run as a user runs it: in a fresh interpreter, without the suite's jaxtyping import hook.

The suite checks every ``pastel_core`` shape annotation at run time (pyproject's ``--jaxtyping-packages``),
so in-process a wrong shape fails in jaxtyping before pastel's own check can run. What a user gets is
pastel's error: tests of error paths ask for it here."""

import json
import subprocess
import sys
import textwrap

from tests.helpers.source import ROOT

_REPORT = """
import json, sys
try:
    exec(compile(sys.argv[1], "<test>", "exec"), {})
except Exception as error:
    print(json.dumps({"type": type(error).__name__, "module": type(error).__module__, "message": str(error)}))
else:
    print(json.dumps(None))
"""


def error_without_type_hooks(code: str) -> dict | None:
    """The exception ``code`` raises in a plain interpreter, as ``{"type", "module", "message"}``, or None."""
    result = subprocess.run([sys.executable, "-c", _REPORT, textwrap.dedent(code)], capture_output=True, text=True,
                            cwd=ROOT, timeout=300, check=True)
    return json.loads(result.stdout.strip().splitlines()[-1])
