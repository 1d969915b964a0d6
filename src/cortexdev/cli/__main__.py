"""``python -m cortexdev.cli``: the ``cortexdev`` command."""

from cortexdev.cli import app

app()
