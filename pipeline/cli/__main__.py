"""``python -m pipeline.cli`` runs the aptmd command line."""

from pipeline.cli import main

main()
