# The image of `cobot serve` and `cobot worker` (docker-compose.yml runs both from it).
#   docker build -t cobot .
#   docker run --rm -e COBOT_DATABASE_URL=... -e COBOT_REDIS_URL=... cobot worker
# Configuration is COBOT_* environment variables only (server/core/config.py).
FROM python:3.11-slim-bookworm

# pybullet's EGL renderer plugin (Mesa, on the CPU; the camera falls back to TinyRenderer without
# it) and the C/C++ runtime OpenCV and PyTorch load; pg_dump for `cobot db backup` (Debian 12's
# client is PostgreSQL 15, the server version of docker-compose.yml).
RUN apt-get update \
    && apt-get install -y --no-install-recommends libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri \
       libglib2.0-0 libgomp1 postgresql-client \
    && rm -rf /var/lib/apt/lists/*

ENV PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    COBOT_DATA_DIR=/data

WORKDIR /app
# PyTorch first, in a layer of its own that code changes leave alone: the CPU build (PyPI's
# default for Linux is a CUDA build of several GB). The pin is pyproject.toml's.
RUN pip install --extra-index-url https://download.pytorch.org/whl/cpu torch==2.13.0

COPY pyproject.toml README.md alembic.ini ./
COPY server ./server
COPY workers ./workers
COPY sim_backend ./sim_backend
COPY migrations ./migrations
COPY frontend ./frontend
# Editable: the migrations and the operator's page are found beside the code, in /app.
RUN pip install --extra-index-url https://download.pytorch.org/whl/cpu -e . \
    && useradd --create-home --uid 1000 cobot \
    && mkdir -p /data && chown cobot /data

USER cobot
EXPOSE 8000
ENTRYPOINT ["cobot"]
CMD ["serve"]
