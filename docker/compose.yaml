# docker compose -f docker/compose.yaml up --build
#   one replica, jobs in memory, on port 8080.
# docker compose -f docker/compose.yaml --profile scale up --build
#   also three replicas sharing one PostgreSQL queue behind nginx, on port 8090
#   (docs/deployment.md#job-stores).
x-replica: &replica
  build:
    context: ..
    dockerfile: docker/Dockerfile
  profiles: ["scale"]
  depends_on:
    postgres:
      condition: service_healthy
  stop_grace_period: 40s
  restart: unless-stopped

x-replica-environment: &replica-environment
  BELTRAMI_BIND: "0.0.0.0:8080"
  BELTRAMI_WORKERS: "2"
  BELTRAMI_QUEUE_CAPACITY: "64"
  BELTRAMI_BODY_LIMIT_BYTES: "268435456"
  BELTRAMI_LOG_JSON: "true"
  BELTRAMI_DATABASE_URL: "postgres://beltrami:beltrami@postgres:5432/beltrami"
  BELTRAMI_LEASE_S: "30"
  # Every request comes from nginx: count clients by the address nginx saw (nginx.conf).
  BELTRAMI_CLIENT_HEADER: "X-Real-IP"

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

  postgres:
    image: postgres:15
    profiles: ["scale"]
    environment:
      POSTGRES_USER: beltrami
      POSTGRES_PASSWORD: beltrami
      POSTGRES_DB: beltrami
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "beltrami", "-d", "beltrami"]
      interval: 5s
      timeout: 5s
      retries: 10
    restart: unless-stopped

  # A fixed name per replica: a restarted replica takes back its interrupted jobs at once.
  replica-1:
    <<: *replica
    environment:
      <<: *replica-environment
      BELTRAMI_REPLICA_NAME: "replica-1"
  replica-2:
    <<: *replica
    environment:
      <<: *replica-environment
      BELTRAMI_REPLICA_NAME: "replica-2"
  replica-3:
    <<: *replica
    environment:
      <<: *replica-environment
      BELTRAMI_REPLICA_NAME: "replica-3"

  nginx:
    image: nginx:1.27
    profiles: ["scale"]
    ports:
      - "8090:8090"
    volumes:
      - ./nginx.conf:/etc/nginx/nginx.conf:ro
    depends_on:
      - replica-1
      - replica-2
      - replica-3
    restart: unless-stopped

volumes:
  postgres-data:
