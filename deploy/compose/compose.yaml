# The service on three replicas sharing one PostgreSQL, behind a reverse proxy (docs/deploy.md).
# From the repository's root:
#
#   pw=$(head -c 24 /dev/urandom | base64 | tr -d '/+=')
#   printf %s "$pw" > deploy/compose/postgres_password
#   printf 'postgres://reasonable:%s@postgres:5432/reasonable' "$pw" > deploy/compose/db_url
#   head -c 32 /dev/urandom | base64 > deploy/compose/token
#   docker compose -f deploy/compose/compose.yaml up -d --build
#   curl -H "Authorization: Bearer $(cat deploy/compose/token)" -d '{"scenario": ""}' -H 'content-type: application/json' http://localhost:8080/v1/runs
#   docker compose -f deploy/compose/compose.yaml down
#
# Any replica answers for every run: a run started through one is listed, streamed, explained
# and drawn by all; a replica that dies has its runs closed as interrupted by another within
# the lease (--lease-s, 10 s). The proxy spreads requests over the three and keeps event
# streams unbuffered.
name: reasonable

x-replica: &replica
  build:
    context: ../..
  image: reasonable:0.1.0
  command:
    - serve
    - --addr=0.0.0.0:8080
    - --token-file=/run/secrets/token
    - --allowed-hosts=*
    - --max-queued=256
    # The database's URL, password included, from a secret file (not the process list).
    - --db-file=/run/secrets/db_url
  secrets: [token, db_url]
  depends_on:
    postgres:
      condition: service_healthy
  restart: unless-stopped
  healthcheck:
    test: ["CMD", "bash", "-c", "exec 3<>/dev/tcp/127.0.0.1/8080 && printf 'GET /healthz HTTP/1.0\\r\\nHost: localhost\\r\\n\\r\\n' >&3 && grep -q ok <&3"]
    interval: 10s
    timeout: 3s
    retries: 3

services:
  postgres:
    image: postgres:15-bookworm
    environment:
      POSTGRES_USER: reasonable
      POSTGRES_DB: reasonable
      POSTGRES_PASSWORD_FILE: /run/secrets/postgres_password
    secrets: [postgres_password]
    volumes:
      - postgres:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "reasonable", "-d", "reasonable"]
      interval: 2s
      timeout: 3s
      retries: 30
    restart: unless-stopped

  replica-1: *replica
  replica-2: *replica
  replica-3: *replica

  proxy:
    image: nginx:1.27-bookworm
    ports:
      - "8080:8080"
    volumes:
      - ./nginx.conf:/etc/nginx/nginx.conf:ro
    depends_on: [replica-1, replica-2, replica-3]
    restart: unless-stopped

secrets:
  token:
    file: ./token
  db_url:
    file: ./db_url
  postgres_password:
    file: ./postgres_password

volumes:
  postgres:
