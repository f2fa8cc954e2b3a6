"""``python -m pipeline.cli`` runs the aptmd command line."""

from pipeline.cli import app

app(prog_name="aptmd")
