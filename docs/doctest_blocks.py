"""MkDocs hook: render the docstrings' doctest examples (``>>>`` lines) as code.

The package's docstrings are reST-flavoured plain text whose examples are doctest
blocks (run by pytest's ``--doctest-modules``). Markdown would read them as paragraphs
(``x[1][0]`` even as a reference link); this Markdown preprocessor wraps every run of
lines that starts with ``>>>`` and ends at a blank line into a ``pycon`` code fence.
Fenced blocks already in a page are left alone.
"""
from __future__ import annotations

import re

from markdown import Extension
from markdown.preprocessors import Preprocessor
from mkdocs.plugins import event_priority

_FENCE = re.compile(r"^\s*(```|~~~)")


class _DoctestPreprocessor(Preprocessor):
    def run(self, lines):
        out, fence, i = [], None, 0
        while i < len(lines):
            line = lines[i]
            m = _FENCE.match(line)
            if fence is None and m:
                fence = m.group(1)
            elif fence is not None and line.strip().startswith(fence):
                fence = None
            elif fence is None and line.lstrip().startswith(">>>"):
                indent = line[:len(line) - len(line.lstrip())]
                block = []
                while i < len(lines) and lines[i].strip():
                    block.append(lines[i][len(indent):] if lines[i].startswith(indent)
                                 else lines[i].lstrip())
                    i += 1
                out += ["", indent + "```pycon"] + [indent + b for b in block] + \
                       [indent + "```", ""]
                continue
            out.append(line)
            i += 1
        return out


class DoctestExtension(Extension):
    def extendMarkdown(self, md):
        # after whitespace normalisation (30), before the fenced-code stash (25)
        md.preprocessors.register(_DoctestPreprocessor(md), "doctest_blocks", 27)


@event_priority(100)          # before mkdocstrings reads the Markdown extensions
def on_config(config, **kwargs):
    config.markdown_extensions.append(DoctestExtension())
    return config
