"""The docstrings the documentation renders read as intended: an example is a literal block (code),
not an indented quotation. (The whole site is checked by ``make -C docs html``, warnings as errors.)"""

import pytest

docutils_core = pytest.importorskip("docutils.core")


def literal_blocks(text: str) -> list[str]:
    """The literal blocks of a docstring, rendered by docutils as Sphinx renders it."""
    from docutils import nodes

    tree = docutils_core.publish_doctree(text, settings_overrides={"report_level": 5})
    return [n.astext() for n in tree.findall(nodes.literal_block)]


def test_integrator_example_renders_as_code():
    from so3control.components import integrators

    blocks = literal_blocks(integrators.__doc__)
    assert any("class Kutta3(Integrator):" in b for b in blocks), blocks
    assert any(b.startswith("rk4") for b in blocks), blocks  # the built-ins' table, in columns
