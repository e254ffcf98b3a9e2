# docker compose -f docker/compose.yaml up --build
services:
  beltrami:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    ports:
      - "8080:8080"
    environment:
      BELTRAMI_BIND: "0.0.0.0:8080"
      BELTRAMI_WORKERS: "2"
      BELTRAMI_QUEUE_CAPACITY: "64"
      BELTRAMI_BODY_LIMIT_BYTES: "268435456"
      BELTRAMI_LOG_JSON: "true"
    stop_grace_period: 40s
    restart: unless-stopped
