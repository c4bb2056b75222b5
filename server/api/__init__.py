"""The REST API: one router per resource in `server/api/routes/`, joined in `api_router()`."""
