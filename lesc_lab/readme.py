"""The README's generated blocks: the text between a pair of markers, rewritten from the committed results."""

from __future__ import annotations

from pathlib import Path


def replace_block(readme: Path, begin: str, end: str, body: str) -> bool:
    """Put ``body`` between ``begin`` and ``end`` in ``readme``; True if the file changed.

    Raises:
        SystemExit: the README lacks either marker (naming both).
    """
    text = readme.read_text()
    if begin not in text or end not in text:
        raise SystemExit(f"{readme} has no markers {begin} … {end}")
    head, rest = text.split(begin, 1)
    _old, tail = rest.split(end, 1)
    new = f"{head}{begin}\n{body}\n{end}{tail}"
    readme.write_text(new)
    return new != text
