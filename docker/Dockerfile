# BotLab ground station and fake bot: one image, two services (compose.yaml, docs/server.md).
# Build from the repository root:  docker build -f docker/Dockerfile -t botlab .
#
# BASE: a Debian-based Python 3.11 image with apt. `make container-check` builds a stand-in from
# Debian's own packages where no container registry answers (docker/check.py).
ARG BASE=python:3.11-slim

FROM ${BASE} AS base
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    VIRTUAL_ENV=/opt/venv \
    PATH=/opt/venv/bin:$PATH
# libglib2.0-0: lcm's _lcm.so links libglib-2.0.so.0, which no slim Python image carries.
RUN apt-get update \
    && apt-get install -y --no-install-recommends libglib2.0-0 \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --create-home --uid 1000 --user-group botlab


# The dependencies, from the lock only (this stage is cached until docker/requirements.lock
# changes).
FROM base AS build
COPY docker/requirements.lock /tmp/requirements.lock
RUN python -m venv "$VIRTUAL_ENV" \
    && pip install --require-hashes -r /tmp/requirements.lock


# SLAM's kernels compiled ahead of time (server/slam/aot.py, as `make venv` does), from the
# kernel modules and what they import only (server/slam, botlab/types.py), so that they are
# rebuilt only when those change (a build that misses an import fails at --check).
# SLAM_CPU: the CPU the kernels are compiled for; "generic" runs on any CPU of the
# architecture ("host": this build machine's, faster there, may not start elsewhere).
# The C and C++ compilers (numba's compiler check wants both) and Python's headers (there in
# the official images; python3-dev where the base is Debian's python3) stay in this stage.
FROM build AS kernels
RUN headers="$(python -c 'import os, sysconfig; print("" if os.path.exists(os.path.join(sysconfig.get_path("include"), "Python.h")) else "python3-dev")')" \
    && apt-get update \
    && apt-get install -y --no-install-recommends gcc g++ libc6-dev $headers \
    && rm -rf /var/lib/apt/lists/*
ARG SLAM_CPU=generic
WORKDIR /app
COPY botlab/__init__.py botlab/types.py botlab/
COPY server/__init__.py server/__init__.py
COPY server/slam server/slam
RUN python -m server.slam.aot --cpu "$SLAM_CPU" \
    && python -m server.slam.aot --check


FROM base
WORKDIR /app
COPY --from=build /opt/venv /opt/venv
# The project in place (editable: the dashboard in /app/web and the worlds stay where the
# server finds them), read-only to the user it runs as; bytecode compiled once, here.
COPY . .
COPY --from=kernels /app/server/slam/_kernels_aot* server/slam/
RUN pip install --no-deps --no-build-isolation --no-compile -e . \
    && rm -rf botlab.egg-info \
    && python -m compileall -q -j 0 botlab bot server lcmtypes \
    && install -d -o botlab -g botlab /data /home/botlab/.cache/numba
USER botlab
# /data: runs, maps, missions, recordings (a volume in compose.yaml). numba's cache, filled
# here for the kernels the fake bot, the planner and the explorer compile at first use.
ENV BOTLAB_DATA_DIR=/data \
    NUMBA_CACHE_DIR=/home/botlab/.cache/numba
RUN python docker/warm_numba.py
EXPOSE 8000 8080
# Docker-format images keep this; OCI images (podman's default) drop it, so compose.yaml
# declares the same check for both engines.
HEALTHCHECK --interval=30s --timeout=5s --start-period=60s CMD ["botlab", "health"]
CMD ["botlab", "serve"]
