# Scale-out services for Cobot Demonstrator. The embedded default (`cobot serve`) needs none of
# this: SQLite, the simulated Panda and the worker all run in one process.
#
# For now this file provides the shared services a scaled-out deployment uses; the server and
# worker images join it once the task queue and the database exist.
#   docker compose up -d postgres redis
#   COBOT_DATABASE_URL=postgresql+psycopg://cobot@127.0.0.1:5432/cobot \
#   COBOT_REDIS_URL=redis://127.0.0.1:6379/0 cobot serve
services:
  postgres:
    image: postgres:16
    environment:
      POSTGRES_USER: cobot
      POSTGRES_DB: cobot
      POSTGRES_HOST_AUTH_METHOD: trust
    ports: ["127.0.0.1:5432:5432"]
    volumes: ["cobot-db:/var/lib/postgresql/data"]
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "cobot"]
      interval: 5s
      retries: 10
  redis:
    image: redis:7
    ports: ["127.0.0.1:6379:6379"]
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      retries: 10
volumes:
  cobot-db:
