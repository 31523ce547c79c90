# Cobot Demonstrator scaled out: PostgreSQL, Redis, the API server and any number of training
# workers. The embedded default (`cobot serve`) needs none of this: SQLite, the simulated Panda
# and a worker all run in one process.
#
#   COBOT_API_TOKEN=$(openssl rand -hex 16) docker compose up -d --build --scale worker=3
#   curl -H "Authorization: Bearer $COBOT_API_TOKEN" http://127.0.0.1:8000/api/training-runs
#   docker compose exec server cobot db backup /data/cobot.dump   # a pg_dump archive
#
# The server listens on all interfaces, so it requires COBOT_API_TOKEN (compose refuses to start
# without it). Workers need only PostgreSQL and Redis: frames and model weights live in the
# database; one killed mid-run leaves a run that another worker resumes from its checkpoint.
# Every setting is a COBOT_* variable (server/core/config.py).
#
# A restart of Redis or PostgreSQL loses nothing (docs/benchmarks.md, "Faults"): the server and
# the workers reconnect by themselves; while PostgreSQL is away the API answers 503 with
# Retry-After; a training asked for while Redis is away is queued all the same (the database row
# is the truth) and reaches the queue once Redis is back.
#
# Clocks: a training run's heartbeat is written with the database server's clock (PostgreSQL's
# now()) and compared with the same clock by every worker's reaper, so the workers' own clocks
# may disagree with it (by minutes, even) without a live run being re-queued as stale or a dead
# one kept alive. Run NTP on every machine anyway: the logs carry each machine's own time.
#
# Only PostgreSQL and Redis, for a `cobot serve` on this machine:
#   docker compose up -d postgres redis
#   COBOT_DATABASE_URL=postgresql+psycopg://cobot@127.0.0.1:5432/cobot \
#   COBOT_REDIS_URL=redis://127.0.0.1:6379/0 cobot serve

x-cobot: &cobot
  build: .
  image: cobot-demonstrator
  restart: unless-stopped
  depends_on:
    postgres:
      condition: service_healthy
    redis:
      condition: service_healthy

x-cobot-environment: &cobot-environment
  COBOT_DATABASE_URL: postgresql+psycopg://cobot@postgres:5432/cobot
  COBOT_REDIS_URL: redis://redis:6379/0
  COBOT_QUEUE_NAME: cobot
  COBOT_TRAINING_STALE_AFTER_S: "30"

services:
  postgres:
    # 15: the version the tests run against, and the pg_dump of the cobot image (Debian 12).
    image: postgres:15
    environment:
      POSTGRES_USER: cobot
      POSTGRES_DB: cobot
      POSTGRES_HOST_AUTH_METHOD: trust  # reachable only on the compose network and 127.0.0.1
    ports: ["127.0.0.1:5432:5432"]
    volumes: ["cobot-db:/var/lib/postgresql/data"]
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "cobot", "-d", "cobot"]
      interval: 5s
      retries: 10

  redis:
    image: redis:7
    command: ["redis-server", "--appendonly", "yes"]  # queued trainings survive a restart
    ports: ["127.0.0.1:6379:6379"]
    volumes: ["cobot-queue:/data"]
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      retries: 10

  server:
    <<: *cobot
    command: ["serve"]
    environment:
      <<: *cobot-environment
      COBOT_HOST: 0.0.0.0
      COBOT_PORT: "8000"
      COBOT_API_TOKEN: "${COBOT_API_TOKEN:?set COBOT_API_TOKEN, the API is reachable from other machines}"
      COBOT_EMBEDDED_WORKER: "false"  # the workers train
    ports: ["8000:8000"]
    volumes: ["cobot-data:/data"]
    healthcheck:
      # /api/health answers without the token; python: the slim image has no curl.
      test: ["CMD", "python", "-c",
             "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=5)"]
      interval: 10s
      timeout: 10s
      start_period: 60s
      retries: 5

  worker:
    # docker compose up --scale worker=N: no name, no ports, nothing of its own to keep.
    <<: *cobot
    command: ["worker"]
    environment:
      <<: *cobot-environment
      COBOT_TRAINING_WORKERS: "1"  # training runs at once per container
    stop_grace_period: 30s  # a stopping worker gives its runs back to the queue

volumes:
  cobot-db:
  cobot-queue:
  cobot-data:
