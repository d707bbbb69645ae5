"""The one rule for the toolkit's HTML pages: data-derived text is escaped, and the page forbids what it does not use.

Every page (review pages, galleries, the reproduction report) is written from data a researcher may have been
sent: annotation attributes, file names, category names, notes and reasons. Two layers keep a planted
``<img src=x onerror=...>`` inert:

- **escaping**: :func:`escape` for text and attribute values built into HTML by hand; :func:`markdown_to_html`
  for Markdown documents, rendered with raw HTML *disabled* (a ``<tag>`` in the text comes out as text);
- **a Content-Security-Policy** (:func:`csp_meta`, first thing in ``<head>``): no script runs but the page's own
  inline scripts, each allowed by its SHA-256 hash (no ``'unsafe-inline'``, so inline event handlers and
  ``javascript:`` URLs never run); no network fetches; images only from the page's folder or ``data:`` URIs.
"""

from __future__ import annotations

import base64
import hashlib
import html
from collections.abc import Iterable


def escape(value: object) -> str:
    """``str(value)`` with ``& < > " '`` escaped: safe as element text and inside a quoted attribute value."""
    return html.escape(str(value), quote=True)


def script_hash(script: str) -> str:
    """The CSP source that allows exactly the inline ``<script>script</script>``."""
    digest = hashlib.sha256(script.encode("utf-8")).digest()
    return "'sha256-" + base64.b64encode(digest).decode("ascii") + "'"


def content_security_policy(scripts: Iterable[str] = ()) -> str:
    """The policy of a self-contained page whose only scripts are ``scripts`` (their exact text)."""
    allowed = " ".join(script_hash(script) for script in scripts) or "'none'"
    return ("default-src 'none'; img-src 'self' data: blob:; style-src 'unsafe-inline'; "
            f"script-src {allowed}; base-uri 'none'; form-action 'none'; object-src 'none'")


def csp_meta(scripts: Iterable[str] = ()) -> str:
    """The ``<meta http-equiv="Content-Security-Policy">`` element for :func:`content_security_policy`."""
    return f'<meta http-equiv="Content-Security-Policy" content="{escape(content_security_policy(scripts))}">'


def markdown_to_html(text: str, extensions: Iterable[str] = ("tables",)) -> str:
    """The HTML of a Markdown document whose text may hold data: any raw HTML in it is rendered as text.

    Python-Markdown runs without its raw-HTML block and inline processors (its documented replacement for the
    removed ``safe_mode``), so ``<img onerror=...>`` in a cell or heading comes out as the literal text."""
    import markdown as markdown_lib
    from markdown.extensions import Extension

    class NoRawHtml(Extension):
        def extendMarkdown(self, md):  # noqa: N802 (Python-Markdown's name)
            md.preprocessors.deregister("html_block")
            md.inlinePatterns.deregister("html")

    return markdown_lib.markdown(text, extensions=[*extensions, NoRawHtml()])


def page_head(title: str, style: str = "", scripts: Iterable[str] = ()) -> str:
    """``<head>`` of a page: charset, the CSP for ``scripts``, the escaped title and the style sheet."""
    return (f'<head><meta charset="utf-8">{csp_meta(scripts)}<title>{escape(title)}</title>'
            + (f"<style>{style}</style>" if style else "") + "</head>")
