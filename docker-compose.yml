# Default: the study on embedded SQLite in a named volume.
#   docker compose up --build
# PostgreSQL instead (for labs that outgrow one machine):
#   docker compose --profile postgres up --build app-postgres
# Two app processes behind nginx on one PostgreSQL (README, "Scaling out"; deploy/nginx-scale.conf):
#   docker compose --profile scale up --build proxy
# Set STUDY_ADMIN_PASSWORD (and for `scale` STUDY_SECRET_KEY) in the environment or an .env file
# beside this one.
services:
  app:
    build: .
    ports:
      - "${STUDY_PORT:-8000}:8000"
    environment:
      STUDY_ADMIN_PASSWORD: ${STUDY_ADMIN_PASSWORD:?set STUDY_ADMIN_PASSWORD}
      STUDY_PUBLIC_URL: ${STUDY_PUBLIC_URL:-}
    volumes:
      - study-data:/app/data
    healthcheck: &healthcheck
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 3
    restart: unless-stopped

  postgres:
    profiles: ["postgres", "scale"]
    image: postgres:16
    environment:
      POSTGRES_USER: study
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-study}
      POSTGRES_DB: study
    volumes:
      - study-postgres:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U study -d study"]
      interval: 2s
      retries: 30
    restart: unless-stopped

  app-postgres:
    profiles: ["postgres"]
    build: .
    ports:
      - "${STUDY_PORT:-8000}:8000"
    environment:
      STUDY_ADMIN_PASSWORD: ${STUDY_ADMIN_PASSWORD:?set STUDY_ADMIN_PASSWORD}
      STUDY_PUBLIC_URL: ${STUDY_PUBLIC_URL:-}
      STUDY_DATABASE_URL: postgresql+psycopg://study:${POSTGRES_PASSWORD:-study}@postgres:5432/study
    volumes:
      - study-data:/app/data
    depends_on:
      postgres:
        condition: service_healthy
    healthcheck: *healthcheck
    restart: unless-stopped

  # Scale out: each participant's playback and 3D view live in the process that serves them, so
  # the proxy sends every request of a participant to the same one (a hash of their token). Each
  # process has its own name (X-Study-Process, stored with the sections it plays); they share the
  # database, the dashboard's signing key and password. Only the proxy's port is published.
  app-1: &scaled-app
    profiles: ["scale"]
    build: .
    expose:
      - "8000"
    environment: &scaled-environment
      STUDY_PROCESS_NAME: app-1
      STUDY_ADMIN_PASSWORD: ${STUDY_ADMIN_PASSWORD:?set STUDY_ADMIN_PASSWORD}
      STUDY_SECRET_KEY: ${STUDY_SECRET_KEY:?set STUDY_SECRET_KEY (the processes share sign-ins)}
      STUDY_PUBLIC_URL: ${STUDY_PUBLIC_URL:-}
      STUDY_DATABASE_URL: postgresql+psycopg://study:${POSTGRES_PASSWORD:-study}@postgres:5432/study
      # The proxy's address on the compose network is not known in advance; the app ports are
      # reachable only from that network.
      STUDY_TRUSTED_PROXIES: "*"
    volumes:
      - study-data-scale:/app/data
    depends_on:
      postgres:
        condition: service_healthy
    healthcheck: *healthcheck
    restart: unless-stopped

  app-2:
    <<: *scaled-app
    environment:
      <<: *scaled-environment
      STUDY_PROCESS_NAME: app-2

  proxy:
    profiles: ["scale"]
    image: nginx:1.27
    ports:
      - "${STUDY_PORT:-8000}:8080"
    volumes:
      - ./deploy/nginx-scale.conf:/etc/nginx/conf.d/default.conf:ro
    depends_on:
      app-1:
        condition: service_healthy
      app-2:
        condition: service_healthy
    restart: unless-stopped

volumes:
  study-data:
  study-data-scale:
  study-postgres:
