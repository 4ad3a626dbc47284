# dlcc scaled out: one API, two workers, Redis (queue) and PostgreSQL (jobs table).
#   docker compose -f docker/compose.yaml up --build
#   docker compose -f docker/compose.yaml exec api cat /data/api-token    # the API token
# With DLCC_API_TOKEN unset (here, or in docker/.env) the API generates one (32 random bytes) on
# first start into /data/api-token (DLCC_API_TOKEN_FILE, in the data volume). A weak token
# (under 32 random bytes' worth) stops start-up. Other host names: DLCC_ALLOWED_HOSTS.
# The PostgreSQL and Redis passwords have no default: `dlcc compose-env` writes docker/.env with
# fresh random ones (32 bytes each; it never overwrites an existing file).
# (No top-level `name:`: the project is named after this folder, which also keeps the file
# valid for the older `docker-compose` 1.29, used here to validate it.)

x-dlcc-env: &dlcc-env
  DLCC_ENV: ${DLCC_ENV:-production}
  DLCC_API_TOKEN: ${DLCC_API_TOKEN:-}
  DLCC_API_TOKEN_FILE: /data/api-token
  DLCC_ALLOWED_HOSTS: ${DLCC_ALLOWED_HOSTS:-localhost,127.0.0.1,::1,[::1]}
  DLCC_DATABASE_URL: postgresql+psycopg://dlcc:${POSTGRES_PASSWORD:?run dlcc compose-env first}@postgres:5432/dlcc
  DLCC_QUEUE_URL: redis://:${REDIS_PASSWORD:?run dlcc compose-env first}@redis:6379/0
  DLCC_QUEUE_NAME: dlcc
  DLCC_HEARTBEAT_TIMEOUT: "20"
  DLCC_JOB_TIME_LIMIT: "3600"
  DLCC_DATA_DIR: /data

x-worker: &worker
  image: dlcc:latest
  command: ["dlcc", "worker", "--concurrency", "1"]
  init: true  # an init as PID 1 reaps the detached background compiles (app/solver/nlp/compiled.py)
  environment: *dlcc-env
  volumes:
    - dlcc-data:/data  # the metrics directory /data/metrics (summed by the API's /metrics) and downloads
  depends_on:
    api:
      condition: service_healthy
    redis:
      condition: service_healthy
  restart: unless-stopped
  stop_signal: SIGINT
  stop_grace_period: 5m

services:
  api:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: dlcc:latest
    command: ["dlcc", "serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "0"]
    init: true
    environment: *dlcc-env
    ports:
      - "${DLCC_PORT:-8000}:8000"
    volumes:
      - dlcc-data:/data
    depends_on:
      postgres:
        condition: service_healthy
      redis:
        condition: service_healthy
    restart: unless-stopped

  worker-1:
    <<: *worker

  worker-2:
    <<: *worker

  redis:
    image: redis:7-alpine
    # requirepass: only the dlcc services (which know REDIS_PASSWORD) may read or write the queue
    command: ["sh", "-c", "exec redis-server --appendonly yes --requirepass \"$$REDIS_PASSWORD\""]
    environment:
      REDIS_PASSWORD: ${REDIS_PASSWORD:?run dlcc compose-env first}
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD-SHELL", "redis-cli --no-auth-warning -a \"$$REDIS_PASSWORD\" ping | grep -q PONG"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  postgres:
    image: postgres:16-alpine
    environment:
      POSTGRES_USER: dlcc
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?run dlcc compose-env first}
      POSTGRES_DB: dlcc
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U dlcc -d dlcc"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

volumes:
  dlcc-data:
  redis-data:
  postgres-data:
