"""Build the API reference of atrias_pin from its docstrings (pdoc): ``python docs/api/build.py
[OUT_DIR]`` (default ``build/api/``; open ``OUT_DIR/atrias_pin.html``). Needs ``pip install
"atrias-pin[docs]"`` (pdoc). ``tests/test_docs.py`` builds it, so a docstring that breaks the
reference fails the tests.

One page per module; a package's page lists its public names (``__all__``), so the reference of
``atrias_pin.logs``, ``atrias_pin.sim``, ... is what those packages export.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

#: The modules documented (each with its submodules).
MODULES = ("atrias_pin",)


def build(out_dir: str | Path = "build/api") -> list[str]:
    """Write the HTML reference into ``out_dir``; returns the warnings pdoc gave (text)."""
    import pdoc
    import pdoc.render

    pdoc.render.configure(docformat="restructuredtext", show_source=False,
                          footer_text="atrias-pin API reference (generated from the docstrings)")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pdoc.pdoc(*MODULES, output_directory=Path(out_dir))
    return [str(w.message) for w in caught]


if __name__ == "__main__":
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "build/api")
    problems = build(out)
    for text in problems:
        print(f"warning: {text}", file=sys.stderr)
    print(out / "atrias_pin.html")
