# Fake bot + ground station on the host's network (LCM is UDP multicast: host networking lets
# both containers, the host and a real MBot on the LAN share one bus). docs/server.md#docker.
#
#   docker compose -f docker/compose.yaml up --build      # or: podman-compose -f docker/compose.yaml up --build
#   docker compose -f docker/compose.yaml logs server     # the dashboard URL with its token
#   MBOT_LCM_URL='udpm://239.255.76.67:7667?ttl=1' docker compose -f docker/compose.yaml up
#                                                         # a real MBot's bus instead of the fake bot
#
# Variables (all optional): MBOT_LCM_URL (the real MBot's bus: the server listens there and the
# fake bot does not start), BOTLAB_WORLD (the fake bot's world, maze), BOTLAB_LCM_URL (the fake
# bot's bus), BOTLAB_PORT / BOTLAB_VISER_PORT (8000 / 8080), BOTLAB_HOST (the bind address,
# 127.0.0.1: with host networking the host's loopback), BOTLAB_BASE (the image's base).
name: botlab

x-botlab: &botlab
  build:
    context: ..
    dockerfile: docker/Dockerfile
    args:
      BASE: ${BOTLAB_BASE:-python:3.11-slim}
  image: ${BOTLAB_IMAGE:-botlab:latest}
  network_mode: host

services:
  bot:
    <<: *botlab
    restart: on-failure
    environment:
      BOTLAB_LCM_URL: ${BOTLAB_LCM_URL:-udpm://239.255.76.67:7667?ttl=0}
      BOTLAB_WORLD: ${BOTLAB_WORLD:-maze}
      MBOT_LCM_URL: # from the caller's environment, unset if it has none
    command:
      - sh
      - -c
      - |
        if [ -n "$$MBOT_LCM_URL" ]; then
          echo "MBOT_LCM_URL is set: the ground station listens to the MBot there; no fake bot"
          exit 0
        fi
        exec botlab sim --world "$$BOTLAB_WORLD" --speed 1 --seed 0 --lcm-url "$$BOTLAB_LCM_URL"
    healthcheck:
      disable: true

  server:
    <<: *botlab
    restart: unless-stopped
    # No depends_on: with MBOT_LCM_URL the bot exits at once, and podman-compose would wait for
    # it to run; the server needs nothing of it to start (the bus is empty until it talks).
    environment:
      BOTLAB_LCM_URL: ${BOTLAB_LCM_URL:-udpm://239.255.76.67:7667?ttl=0}
      MBOT_LCM_URL:
      BOTLAB_HOST: ${BOTLAB_HOST:-127.0.0.1}
      BOTLAB_PORT: ${BOTLAB_PORT:-8000}
      BOTLAB_VISER_PORT: ${BOTLAB_VISER_PORT:-8080}
    volumes:
      - data:/data
    # The server supervises the SLAM, planner, guidance and explorer nodes itself.
    command:
      - sh
      - -c
      - exec botlab serve --lcm-url "$${MBOT_LCM_URL:-$$BOTLAB_LCM_URL}"
    # The image's HEALTHCHECK, declared here too: OCI images (podman's default) drop it.
    healthcheck:
      test: ["CMD-SHELL", "botlab health"]
      interval: 30s
      timeout: 5s
      start_period: 60s
      retries: 3
    stop_grace_period: 15s

volumes:
  data:
