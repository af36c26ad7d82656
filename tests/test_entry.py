"""cli.entry: a Ctrl-C while the command line imports is one line, status 130."""

from __future__ import annotations

import subprocess
import sys

import pytest

# the command line's import interrupted where jax's would be: a finder that raises
# KeyboardInterrupt for caterjax.cli.main, as SIGINT does inside an import
INTERRUPTED_IMPORT = """
import sys

class Interrupt:
    def find_spec(self, name, path=None, target=None):
        if name == "caterjax.cli.main":
            raise KeyboardInterrupt
        return None

sys.meta_path.insert(0, Interrupt())
from caterjax.cli import cli
cli()
"""


# an interrupt dropped while the command line imports: a garbage-collection callback
# raising KeyboardInterrupt, as SIGINT does when it lands in jax's
DROPPED_IN_IMPORT = """
import gc, sys

class Drop:
    def find_spec(self, name, path=None, target=None):
        if name == "caterjax.cli.main":
            def callback(phase, info):
                gc.callbacks.remove(callback)
                raise KeyboardInterrupt
            gc.callbacks.append(callback)
            gc.collect()
        return None

sys.meta_path.insert(0, Drop())
sys.argv = ["caterjax", "params", "lift"]
from caterjax.cli import cli
cli()
"""


@pytest.mark.parametrize("script", [INTERRUPTED_IMPORT, DROPPED_IN_IMPORT])
def test_ctrl_c_while_importing_is_one_line_and_status_130(tmp_path, script):
    """Until 2026-12-25 a traceback of the import machinery (status 1), or, where
    Python dropped the interrupt ('Exception ignored in ...', a traceback), a command
    that ran to its end: 5 of 20 Ctrl-C sent 0.3-3 s into `caterjax fit`."""
    done = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert done.returncode == 130, done.stderr
    assert done.stderr == "caterjax: interrupted\n" and done.stdout == ""


def test_importing_caterjax_imports_no_jax(tmp_path):
    """The package's names load when first used: the entry point's import of caterjax
    comes before it can handle a Ctrl-C, so it must not spend jax's import there."""
    code = (
        "import sys, caterjax, caterjax.cli\n"
        "assert 'jax' not in sys.modules, 'jax imported'\n"
        "caterjax.simulate\n"
        "assert 'jax' in sys.modules\n"
        "assert set(caterjax.__all__) <= set(dir(caterjax))\n"
        "assert all(getattr(caterjax, n) is not None for n in caterjax.__all__)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
