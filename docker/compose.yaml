# Fake bot + ground station on the host's network (LCM is UDP multicast: host networking lets
# both containers, the host and any real MBot on the LAN share one bus).
#
#   docker compose -f docker/compose.yaml up --build
#   open http://127.0.0.1:8000/ (dashboard) and http://127.0.0.1:8080/ (3D view)
#
# The server binds 127.0.0.1 of the host (host network), as it does outside Docker. To point it
# at a real MBot instead of the fake bot: `docker compose -f docker/compose.yaml up server`
# with BOTLAB_LCM_URL set (see docs/server.md, "Connecting to a real MBot").
name: botlab

x-botlab: &botlab
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: botlab:latest
  network_mode: host
  restart: unless-stopped
  environment:
    BOTLAB_LCM_URL: ${BOTLAB_LCM_URL:-udpm://239.255.76.67:7667?ttl=0}

services:
  bot:
    <<: *botlab
    command:
      - sh
      - -c
      - exec botlab sim --world "${BOTLAB_WORLD:-maze}" --speed 1 --seed 0 --lcm-url "$$BOTLAB_LCM_URL"
    healthcheck:
      disable: true

  server:
    <<: *botlab
    depends_on:
      - bot
    environment:
      BOTLAB_LCM_URL: ${BOTLAB_LCM_URL:-udpm://239.255.76.67:7667?ttl=0}
      BOTLAB_HOST: 127.0.0.1
      BOTLAB_PORT: "8000"
      BOTLAB_VISER_PORT: "8080"
    # The server supervises the SLAM, planner, guidance and explorer nodes itself.
    command: ["botlab", "serve"]
