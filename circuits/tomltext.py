"""Text the toolkit did not choose, made safe inside the TOML it prints for a user to paste.

A file name, a label or a configuration's source can hold a newline, a quote or a control
character; written as it is into a comment or a string, it would end the comment and add keys
(``lab.csv\\n[motor]\\nKa = 0``) or break the file. :func:`toml_string` renders any text as a TOML
basic string that reads back to the same text; :func:`comment_text` renders it for a comment:
one line, its control characters (and the backslash) written as escapes.

Examples
--------
>>> print(toml_string('lab "1"\\n[motor]'))
"lab \\"1\\"\\n[motor]"
>>> print("# from " + comment_text("a.csv\\nKa = 0"))
# from a.csv\\nKa = 0
"""
from __future__ import annotations

__all__ = ["toml_string", "comment_text"]

_ESCAPES = {"\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r", '"': '\\"', "\\": "\\\\"}


def _escaped(text: str, keep_tab: bool) -> str:
    out = []
    for ch in text:
        code = ord(ch)
        if ch in _ESCAPES and not (keep_tab and ch == "\t"):
            out.append(_ESCAPES[ch])
        elif code < 0x20 or code == 0x7F or 0xD800 <= code <= 0xDFFF:   # TOML allows none of these raw
            out.append(f"\\u{code:04X}" if code < 0xD800 or code > 0xDFFF else "\\uFFFD")
        else:
            out.append(ch)
    return "".join(out)


def toml_string(text) -> str:
    """``text`` as a TOML basic string (quoted), which ``tomllib`` reads back to ``text``."""
    if not isinstance(text, str):
        raise ValueError(f"a TOML string must be text, got {type(text).__name__}")
    return '"' + _escaped(text, keep_tab=False) + '"'


def comment_text(text) -> str:
    """``text`` (anything: it is shown with ``str``) fit for a TOML comment: one line, escaped."""
    return _escaped(str(text), keep_tab=True).replace('\\"', '"')
