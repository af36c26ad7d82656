"""`python -m caterjax.cli`: the command line."""

from .main import cli

cli()
