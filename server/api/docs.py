"""The REST documentation, offline: Swagger UI at `/docs` and ReDoc at `/redoc` with their assets
served from `web/vendor/` (refreshed by `web/vendor/refresh.sh`), not from a CDN, and no web
fonts, so they work on a robot's network with no internet."""

from __future__ import annotations

from fastapi import FastAPI
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

from server.core.config import REPO_ROOT

VENDOR = REPO_ROOT / "web" / "vendor"
ASSETS = "/docs/assets"


def add_docs(app: FastAPI) -> None:
    """Routes `/docs` and `/redoc` and the assets they load (the app is made with
    `docs_url=None, redoc_url=None`)."""
    app.mount(ASSETS, StaticFiles(directory=VENDOR), name="docs-assets")
    title = f"{app.title}: REST API"
    # relative URLs: /docs and /redoc load them from the same origin and path prefix
    openapi = app.openapi_url.lstrip("/") if app.openapi_url else "openapi.json"

    @app.get("/docs", include_in_schema=False)
    def swagger_ui() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=openapi,
            title=title,
            swagger_js_url="docs/assets/swagger-ui/swagger-ui-bundle.js",
            swagger_css_url="docs/assets/swagger-ui/swagger-ui.css",
            swagger_favicon_url="docs/assets/swagger-ui/favicon-32x32.png",
            # no badge fetched from the online spec validator
            swagger_ui_parameters={"validatorUrl": None},
        )

    @app.get("/redoc", include_in_schema=False)
    def redoc() -> HTMLResponse:
        return get_redoc_html(
            openapi_url=openapi,
            title=title,
            redoc_js_url="docs/assets/redoc/redoc.standalone.js",
            redoc_favicon_url="docs/assets/swagger-ui/favicon-32x32.png",
            with_google_fonts=False,
        )
