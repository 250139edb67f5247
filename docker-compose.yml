# Default: the study on embedded SQLite in a named volume.
#   docker compose up --build
# PostgreSQL instead (for labs that outgrow one machine):
#   docker compose --profile postgres up --build app-postgres
# Set STUDY_ADMIN_PASSWORD in the environment or an .env file beside this one.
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
    profiles: ["postgres"]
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

volumes:
  study-data:
  study-postgres:
