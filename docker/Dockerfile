# BotLab ground station and fake bot: one image, two services (see compose.yaml, docs/server.md).
# Build from the repository root:  docker build -f docker/Dockerfile -t botlab .
FROM python:3.11-slim

ENV PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

WORKDIR /app

# Dependencies first (cached while only the sources change).
COPY pyproject.toml README.md ./
COPY botlab/__init__.py botlab/__init__.py
COPY bot/__init__.py bot/__init__.py
COPY server/__init__.py server/__init__.py
COPY lcmtypes/__init__.py lcmtypes/__init__.py
RUN pip install . && pip uninstall -y botlab

# The project itself. Installed in place (editable) so that the dashboard in /app/web and the
# worlds stay next to the code the server finds them with.
COPY . .
RUN pip install --no-deps -e . \
    && useradd --create-home --uid 1000 botlab \
    && chown -R botlab:botlab /app
USER botlab

# numba's on-disk cache (cache=True kernels) in a place the user can write.
ENV BOTLAB_WEB_DIR=/app/web \
    NUMBA_CACHE_DIR=/tmp/numba-cache
EXPOSE 8000 8080
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s \
    CMD python -c "import urllib.request,os; urllib.request.urlopen('http://127.0.0.1:' + os.environ.get('BOTLAB_PORT', '8000') + '/api/state', timeout=2)" || exit 1
CMD ["botlab", "serve"]
