"""``studyctl serve``: a live dashboard of the studies in a runs folder.

:mod:`.data` reads what a page shows from the study records and their run journals — read
only, the same freshest source ``studyctl status`` reads, so a running study's writer is
never blocked or touched; :mod:`.app` serves it (Starlette on uvicorn: a small, standard
ASGI stack) as HTML pages and as JSON (``/api/studies``, ``/api/studies/NAME``); the page
(:mod:`.page`) is plain HTML with a short script that polls the JSON and draws the
convergence plots as SVG — nothing fetched from the internet.
"""
