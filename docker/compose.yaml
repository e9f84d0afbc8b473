# An example deployment: one Panasonic-style camera on the LAN, masked on port 8080.
#   LOBBY_CAMERA_PASSWORD=... RESPECTFUL_GUARD_PASSWORD=... docker compose -f docker/compose.yaml up
# Viewers log in as `guard` with RESPECTFUL_GUARD_PASSWORD.
services:
  respectful:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command: ["serve", "--config", "/etc/respectful/compose.toml"]
    ports:
      - "8080:8080"
    environment:
      RUST_LOG: info
      LOBBY_CAMERA_PASSWORD: ${LOBBY_CAMERA_PASSWORD:?set the camera password}
      RESPECTFUL_GUARD_PASSWORD: ${RESPECTFUL_GUARD_PASSWORD:?set the viewer password}
    volumes:
      - ./compose.toml:/etc/respectful/compose.toml:ro
      - ../models:/etc/respectful/models:ro
    read_only: true
    restart: unless-stopped
    stop_grace_period: 10s
