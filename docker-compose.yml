# egosim with PostgreSQL, Redis, the API and Celery workers. Configuration comes only from the environment
# (copy .env.example to .env). Scale simulation workers with:  docker compose up -d --scale worker=4
name: egosim

x-egosim: &egosim
  build: .
  image: egosim:${EGOSIM_IMAGE_TAG:-latest}
  env_file: .env
  environment: &egosim-env
    EGOSIM_DATABASE_URL: postgresql+psycopg://egosim:${POSTGRES_PASSWORD:?Variable not set}@postgres:5432/egosim
    EGOSIM_BROKER_URL: redis://redis:6379/0
    EGOSIM_DATA_DIR: /data
    # Uploads and artifacts in the object store (SeaweedFS below); a cloud bucket: set these three in .env
    # (EGOSIM_S3_ENDPOINT_URL empty for AWS). file:///data/storage = the shared volume instead (docs/service.md).
    EGOSIM_STORAGE_URL: ${EGOSIM_STORAGE_URL:-s3://egosim}
    EGOSIM_S3_ENDPOINT_URL: ${EGOSIM_S3_ENDPOINT_URL-http://seaweedfs:8333}
    AWS_ACCESS_KEY_ID: ${AWS_ACCESS_KEY_ID:-egosim}
    AWS_SECRET_ACCESS_KEY: ${AWS_SECRET_ACCESS_KEY:-egosim-secret}
    AWS_REGION: ${AWS_REGION:-us-east-1}
  volumes:
    - artifacts:/data  # local scratch (spooled uploads, job workspaces); the storage itself with file:// only
  restart: unless-stopped

services:
  postgres:
    image: postgres:16
    environment:
      POSTGRES_USER: egosim
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?Variable not set}
      POSTGRES_DB: egosim
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U egosim -d egosim"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  redis:
    image: redis:7
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redisdata:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  seaweedfs:
    # S3-compatible object store (uploads and artifacts). Only the identity in AWS_* below is accepted.
    image: chrislusf/seaweedfs:latest
    command: ["server", "-dir=/data", "-ip=seaweedfs", "-ip.bind=0.0.0.0", "-s3", "-s3.port=8333",
              "-master.telemetry=false", "-s3.port.iceberg=0", "-s3.port.lance=0"]
    environment:
      AWS_ACCESS_KEY_ID: ${AWS_ACCESS_KEY_ID:-egosim}
      AWS_SECRET_ACCESS_KEY: ${AWS_SECRET_ACCESS_KEY:-egosim-secret}
    volumes:
      - objects:/data
    healthcheck:
      test: ["CMD-SHELL", "wget -q -O /dev/null http://127.0.0.1:9333/cluster/status"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  api:
    <<: *egosim
    command: ["egosim", "serve", "--host", "0.0.0.0", "--port", "8000"]
    ports:
      - "${EGOSIM_PORT:-8000}:8000"
    depends_on:
      postgres: {condition: service_healthy}
      redis: {condition: service_healthy}
      seaweedfs: {condition: service_healthy}
    healthcheck:
      # ready = database, broker and storage all answer (GET /readyz)
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 12
      start_period: 20s

  worker:
    <<: *egosim
    command: ["egosim", "worker", "--name", "egosim@%h", "--concurrency", "${EGOSIM_WORKER_CONCURRENCY:-2}"]
    # A job's worker may be killed at any time (deploys, OOM): its job is re-queued after EGOSIM_STALE_AFTER_S.
    stop_grace_period: 60s
    depends_on:
      api: {condition: service_healthy}  # the API applies migrations first
    healthcheck:
      test: ["CMD-SHELL", "python -c \"import os, sys; from egosim_workers.tasks import create_app; sys.exit(0 if create_app().control.ping(destination=['egosim@' + os.uname().nodename], timeout=3) else 1)\""]
      interval: 30s
      timeout: 10s
      retries: 3
      start_period: 30s

volumes:
  pgdata:
  redisdata:
  artifacts:
  objects:
