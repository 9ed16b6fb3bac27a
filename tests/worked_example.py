"""The worked example of docs/controllers.md, as text: the controller contract's tests install
and fly it, the plug-in notebook writes it word for word."""

from __future__ import annotations

import re
from pathlib import Path

DOC = Path(__file__).resolve().parent.parent / "docs" / "controllers.md"


def worked_example() -> str:
    """The Python block between the worked-example markers of docs/controllers.md."""
    text = DOC.read_text(encoding="utf-8")
    block = re.search(r"<!-- worked example: begin -->\n```python\n(.*?)```\n"
                      r"<!-- worked example: end -->", text, re.S)
    assert block is not None, "docs/controllers.md lost its worked example"
    return block.group(1)
