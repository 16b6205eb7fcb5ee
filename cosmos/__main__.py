"""``python -m cosmos``: the same as the ``cosmos`` command."""

from cosmos.cli import entry

entry()
