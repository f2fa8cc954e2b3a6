"""Reports: HTML and PDF from the same Jinja2 templates, reproducible byte for byte.

``context.build_context`` gathers what the store holds (figures, tables, what is missing);
``render.render_html`` and ``render.render_pdf`` turn it into the two files.
"""
