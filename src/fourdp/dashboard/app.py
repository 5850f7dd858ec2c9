"""The dashboard's web app: pages and JSON over the read-only :mod:`.data` layer."""

from __future__ import annotations

from pathlib import Path

from starlette.applications import Starlette
from starlette.responses import HTMLResponse, JSONResponse
from starlette.routing import Route

from ..errors import UserError
from . import data
from .page import INDEX, STUDY


def make_app(runs: str | Path) -> Starlette:
    """The app serving the studies of the folder ``runs``."""
    runs = Path(runs)

    async def index(request):
        return HTMLResponse(INDEX)

    async def study_page(request):
        return HTMLResponse(STUDY.replace("{{NAME}}", request.path_params["name"]))

    async def api_studies(request):
        return JSONResponse({"runs": str(runs), "studies": data.summaries(runs)})

    async def api_study(request):
        try:
            return JSONResponse(data.detail(runs, request.path_params["name"]))
        except UserError as exc:
            return JSONResponse({"error": str(exc)}, status_code=404)

    return Starlette(routes=[
        Route("/", index), Route("/study/{name}", study_page),
        Route("/api/studies", api_studies), Route("/api/studies/{name}", api_study)])
